//! `graph_probe SECONDS NODE [PARAM...]`: what `ros2 node list` and `ros2 param list/get/set`
//! would show, from a ros2-client node: the fully qualified names of the nodes announced on
//! `ros_discovery_info` and the logger names seen on `/rosout` during SECONDS, then NODE's
//! parameter names (list_parameters), the values, type codes and descriptors of PARAM...
//! (get_parameters, get_parameter_types, describe_parameters), and the answer to setting the
//! first PARAM to a new string (set_parameters). Prints one JSON object. With
//! `FORMATION_PROBE_EXPECT=/a,/b` it stops collecting as soon as those nodes (and loggers of
//! their base names) were all seen; `FORMATION_PROBE_CALL_TIMEOUT=S` bounds each service wait
//! and call (default 10 s). The JSON also says when each `/rosout` logger was first heard and
//! when the parameter list arrived (s after the probe started). The e2e tests run it inside the
//! private network namespace only (it opens DDS with the environment's discovery settings).

use std::cell::RefCell;
use std::collections::{BTreeMap, BTreeSet};
use std::time::Duration;

use formation_ros::context::{create_context, DdsEnv};
use futures::StreamExt;
use ros2_client::builtin_topics::ros_discovery;
use ros2_client::dds::rustdds::{serialization::CDRDeserializerAdapter, TopicKind};
use ros2_client::entities_info::ParticipantEntitiesInfo;
use ros2_client::parameters::raw;
use ros2_client::qos::History;
use ros2_client::rcl_interfaces::{
    DescribeParametersRequest, DescribeParametersResponse, GetParameterTypesRequest,
    GetParameterTypesResponse, GetParametersRequest, GetParametersResponse, ListParametersRequest,
    ListParametersResponse, SetParametersRequest, SetParametersResponse,
};
use ros2_client::{
    Client, Message, Name, Node, NodeName, NodeOptions, QosProfile, ServiceMapping, ServiceTypeName,
};

fn value_text(v: &raw::ParameterValue) -> String {
    match v.ptype {
        1 => v.boolean_value.to_string(),
        2 => v.int_value.to_string(),
        3 => format!("{:?}", v.double_value),
        4 => v.string_value.clone(),
        t => format!("<type {t}>"),
    }
}

/// A client of `target`'s `service` (`rcl_interfaces/srv/TYPE`), as `ros2 param` makes one.
fn client<Req: Message + Clone + 'static, Resp: Message + 'static>(
    node: &mut Node,
    target: &str,
    service: &str,
    type_name: &str,
) -> Client<Req, Resp> {
    let q = QosProfile::publisher_default().history(History::KeepLast { depth: 1 });
    node.create_client(
        ServiceMapping::Enhanced,
        &Name::new(target, service).unwrap(),
        &ServiceTypeName::new("rcl_interfaces", type_name),
        q.clone(),
        q,
    )
    .expect("client")
}

/// Waits (10 s at most) for the service, then calls it (10 s at most); `None` on a timeout or
/// an error.
async fn call<Req: Message + 'static, Resp: Message + 'static>(
    client: &Client<Req, Resp>,
    node: &Node,
    request: Req,
) -> Option<Resp> {
    // FORMATION_PROBE_CALL_TIMEOUT (s, default 10): shorter for probes that expect no answer
    let timeout = Duration::from_secs_f64(
        std::env::var("FORMATION_PROBE_CALL_TIMEOUT")
            .ok()
            .and_then(|s| s.parse().ok())
            .unwrap_or(10.0),
    );
    let _ = tokio::time::timeout(timeout, client.wait_for_service(node)).await;
    tokio::time::timeout(timeout, client.async_call_service(request))
        .await
        .ok()
        .and_then(|r| r.ok())
}

#[tokio::main(flavor = "current_thread")]
async fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let secs: f64 = args.first().and_then(|s| s.parse().ok()).expect("SECONDS");
    let target = args.get(1).expect("NODE").clone();
    let params: Vec<String> = args[2..].to_vec();
    let expect: Vec<String> = std::env::var("FORMATION_PROBE_EXPECT")
        .map(|s| s.split(',').map(|x| x.to_string()).collect())
        .unwrap_or_default();
    let start = std::time::Instant::now();
    let env = DdsEnv::from_env().expect("environment");
    let ctx = create_context(&env).expect("context");
    let mut node = ctx
        .new_node(
            NodeName::new("/", "graph_probe").unwrap(),
            NodeOptions::new()
                .start_parameter_services(false)
                .read_rosout(true),
        )
        .expect("node");
    let list = client::<ListParametersRequest, ListParametersResponse>(
        &mut node,
        &target,
        "list_parameters",
        "ListParameters",
    );
    let get = client::<GetParametersRequest, GetParametersResponse>(
        &mut node,
        &target,
        "get_parameters",
        "GetParameters",
    );
    let types = client::<GetParameterTypesRequest, GetParameterTypesResponse>(
        &mut node,
        &target,
        "get_parameter_types",
        "GetParameterTypes",
    );
    let describe = client::<DescribeParametersRequest, DescribeParametersResponse>(
        &mut node,
        &target,
        "describe_parameters",
        "DescribeParameters",
    );
    let set = client::<SetParametersRequest, SetParametersResponse>(
        &mut node,
        &target,
        "set_parameters",
        "SetParameters",
    );
    tokio::spawn(node.spinner().expect("spinner").spin());

    // ros_discovery_info: transient local, one sample per participant listing all its nodes
    let dp = ctx.domain_participant();
    let topic = dp
        .create_topic(
            ros_discovery::TOPIC_NAME.to_string(),
            ros_discovery::TYPE_NAME.to_string(),
            &ros_discovery::QOS_PUB,
            TopicKind::NoKey,
        )
        .expect("ros_discovery_info topic");
    let reader = dp
        .create_subscriber(&ros_discovery::QOS_PUB)
        .expect("subscriber")
        .create_simple_datareader_no_key::<
            ParticipantEntitiesInfo,
            CDRDeserializerAdapter<ParticipantEntitiesInfo>,
        >(&topic, Some(ros_discovery::QOS_PUB.clone()))
        .expect("reader");
    let participants: RefCell<BTreeMap<String, Vec<String>>> = RefCell::new(BTreeMap::new());
    let loggers: RefCell<BTreeSet<String>> = RefCell::new(BTreeSet::new());
    // when each logger was first heard, s after the probe started (slow secured discovery)
    let first_heard: RefCell<BTreeMap<String, f64>> = RefCell::new(BTreeMap::new());
    let node_names =
        || -> BTreeSet<String> { participants.borrow().values().flatten().cloned().collect() };
    let all_seen = || {
        let nodes = node_names();
        !expect.is_empty()
            && expect
                .iter()
                .all(|e| nodes.contains(e) && loggers.borrow().contains(e.trim_start_matches('/')))
    };
    {
        let collect = async {
            let mut s = Box::pin(reader.as_async_stream());
            while let Some(r) = s.next().await {
                if let Ok(dcc) = r {
                    let p = dcc.into_value();
                    let names = p.nodes().iter().map(|n| n.fully_qualified_name()).collect();
                    participants
                        .borrow_mut()
                        .insert(format!("{:?}", p.gid()), names);
                    if all_seen() {
                        return;
                    }
                }
            }
            std::future::pending::<()>().await
        };
        let rosout = async {
            if let Some(sub) = node.rosout_subscription() {
                let mut s = Box::pin(sub.async_stream());
                while let Some(r) = s.next().await {
                    if let Ok((log, _)) = r {
                        first_heard
                            .borrow_mut()
                            .entry(log.name.clone())
                            .or_insert_with(|| start.elapsed().as_secs_f64());
                        loggers.borrow_mut().insert(log.name);
                        if all_seen() {
                            return;
                        }
                    }
                }
            }
            std::future::pending::<()>().await
        };
        let both = futures::future::select(Box::pin(collect), Box::pin(rosout));
        let _ = tokio::time::timeout(Duration::from_secs_f64(secs), both).await;
    }
    let nodes = node_names();

    let names = call(
        &list,
        &node,
        ListParametersRequest {
            prefixes: vec![],
            depth: 0,
        },
    )
    .await
    .map(|r| r.result.names);
    let listed_after = names.as_ref().map(|_| start.elapsed().as_secs_f64());
    let names = names.unwrap_or_default();
    let values = call(
        &get,
        &node,
        GetParametersRequest {
            names: params.clone(),
        },
    )
    .await
    .map(|r| r.values.iter().map(value_text).collect::<Vec<_>>())
    .unwrap_or_default();
    let type_codes = call(
        &types,
        &node,
        GetParameterTypesRequest {
            names: params.clone(),
        },
    )
    .await
    .map(|r| r.values)
    .unwrap_or_default();
    let descriptors = call(
        &describe,
        &node,
        DescribeParametersRequest {
            names: params.clone(),
        },
    )
    .await
    .map(|r| {
        r.values
            .iter()
            .map(|d| {
                serde_json::json!({"name": d.name, "type": d.r#type, "read_only": d.read_only,
                    "description": d.description})
            })
            .collect::<Vec<_>>()
    })
    .unwrap_or_default();
    let mut set_result = serde_json::Value::Null;
    if let Some(first) = params.first() {
        let value = raw::ParameterValue {
            ptype: 4,
            boolean_value: false,
            int_value: 0,
            double_value: 0.0,
            string_value: "changed".into(),
            byte_array: vec![],
            bool_array: vec![],
            int_array: vec![],
            double_array: vec![],
            string_array: vec![],
        };
        let req = SetParametersRequest {
            parameter: vec![raw::Parameter {
                name: first.clone(),
                value,
            }],
        };
        if let Some(r) = call(&set, &node, req).await {
            if let Some(res) = r.results.first() {
                set_result =
                    serde_json::json!({"successful": res.successful, "reason": res.reason});
            }
        }
    }
    let out = serde_json::json!({
        "nodes": nodes.into_iter().collect::<Vec<_>>(),
        "parameters": names,
        "rosout_loggers": loggers.take().into_iter().collect::<Vec<_>>(),
        "rosout_first_heard_s": first_heard.take(),
        "parameters_listed_after_s": listed_after,
        "values": params
            .iter()
            .zip(values)
            .map(|(k, v)| (k.clone(), serde_json::Value::from(v)))
            .collect::<serde_json::Map<_, _>>(),
        "types": type_codes,
        "descriptors": descriptors,
        "set": set_result,
    });
    println!("{out}");
    drop(node);
}
