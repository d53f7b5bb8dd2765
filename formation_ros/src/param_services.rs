//! The six `rcl_interfaces` parameter services of a node (`~/list_parameters`,
//! `~/get_parameters`, `~/get_parameter_types`, `~/describe_parameters`, `~/set_parameters`,
//! `~/set_parameters_atomically`), so that `ros2 param list|get|describe|dump|set` work on every
//! node of this project. Every parameter is read-only: the settings are fixed at start-up
//! (command line, `-p`, `--params-file`), and a set request is answered with a failure that
//! says so.
//!
//! Why not ros2-client's `Node::spinner()`, which also serves parameters: besides the six
//! services, the spinner subscribes every node to `/clock` and to `ros_discovery_info`. Our
//! nodes take time from message stamps, never from `/clock`, yet each spinner's `/clock` reader
//! woke its node at every simulated step (plant_sim publishes `/clock` at every step): in a
//! lockstep run of the paper's case that cost about a quarter of the steps per second
//! (README, "Runtime benchmarks"). These services have the spinner's service names, types,
//! QoS and request/reply mapping, and answer from a fixed table; unlike the spinner's, their
//! descriptors say `read_only: true` and carry the settings' help text, and `use_sim_time`
//! is read-only like everything else.
//!
//! The answers are pure functions of the table ([`ParameterTable`]), unit-tested here; the
//! served task only moves requests and replies.

use std::collections::BTreeMap;
use std::sync::Arc;

use futures::StreamExt;
use ros2_client::parameters::raw;
use ros2_client::parameters::{NumericRange, ParameterDescriptor};
use ros2_client::qos::History;
use ros2_client::rcl_interfaces::{
    DescribeParametersRequest, DescribeParametersResponse, GetParameterTypesRequest,
    GetParameterTypesResponse, GetParametersRequest, GetParametersResponse, ListParametersRequest,
    ListParametersResponse, ListParametersResult, SetParametersAtomicallyResponse,
    SetParametersRequest, SetParametersResponse,
};
use ros2_client::{Name, Node, ParameterValue, QosProfile, ServiceMapping, ServiceTypeName};

use crate::error::{Error, Result};
use crate::logging::Logger;

/// One served parameter: its value and the one line that `ros2 param describe` shows.
#[derive(Debug, Clone, PartialEq)]
pub struct Served {
    /// The value (fixed for the life of the node).
    pub value: ParameterValue,
    /// Description (the setting's help text).
    pub description: String,
}

/// The parameters of one node, by name (sorted, as `ros2 param list` prints them).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ParameterTable {
    params: BTreeMap<String, Served>,
}

/// The reason a set request fails.
fn read_only_reason(name: &str) -> String {
    format!(
        "parameter `{name}` is read-only: it is fixed at start-up (command line, -p or --params-file)"
    )
}

impl ParameterTable {
    /// A table of `params` (name, value, description).
    pub fn new(params: impl IntoIterator<Item = (String, ParameterValue, String)>) -> Self {
        ParameterTable {
            params: params
                .into_iter()
                .map(|(n, value, description)| (n, Served { value, description }))
                .collect(),
        }
    }

    /// The value of `name`, if declared.
    pub fn get(&self, name: &str) -> Option<&ParameterValue> {
        self.params.get(name).map(|s| &s.value)
    }

    /// `ListParameters`, with rclcpp's semantics: without `prefixes`, every name with fewer than
    /// `depth` `.` separators (`depth` 0: unlimited); otherwise the names equal to a prefix or
    /// below it within `depth` further levels. `prefixes` of the answer are the namespaces
    /// (the part before the last `.`) of the listed names.
    pub fn list(&self, prefixes: &[String], depth: u64) -> ListParametersResult {
        let within = |s: &str| depth == 0 || (s.matches('.').count() as u64) < depth;
        let mut result = ListParametersResult {
            names: vec![],
            prefixes: vec![],
        };
        for name in self.params.keys() {
            let all = prefixes.is_empty() && within(name);
            let under = prefixes.iter().any(|p| {
                name == p
                    || name
                        .strip_prefix(p.as_str())
                        .and_then(|rest| rest.strip_prefix('.'))
                        .is_some_and(|rest| within(&format!(".{rest}")))
            });
            if all || under {
                result.names.push(name.clone());
                if let Some((ns, _)) = name.rsplit_once('.') {
                    if !result.prefixes.iter().any(|p| p == ns) {
                        result.prefixes.push(ns.to_string());
                    }
                }
            }
        }
        result
    }

    /// `GetParameters`: the value of each name, `NOT_SET` for an undeclared one (as rclcpp).
    pub fn get_many(&self, names: &[String]) -> Vec<raw::ParameterValue> {
        names
            .iter()
            .map(|n| {
                self.get(n)
                    .cloned()
                    .unwrap_or(ParameterValue::NotSet)
                    .into()
            })
            .collect()
    }

    /// `GetParameterTypes`: the `ParameterType` code of each name (0, `NOT_SET`, if undeclared).
    pub fn types(&self, names: &[String]) -> Vec<u8> {
        names
            .iter()
            .map(|n| {
                self.get(n)
                    .map(ParameterValue::to_parameter_type_raw)
                    .unwrap_or(raw::ParameterType::NOT_SET)
            })
            .collect()
    }

    /// `DescribeParameters`: type, description and `read_only: true` of each name.
    pub fn describe(&self, names: &[String]) -> Vec<raw::ParameterDescriptor> {
        names
            .iter()
            .map(|n| match self.params.get(n) {
                Some(s) => ParameterDescriptor {
                    name: n.clone(),
                    param_type: s.value.to_parameter_type(),
                    description: s.description.clone(),
                    additional_constraints: "fixed at start-up".to_string(),
                    read_only: true,
                    dynamic_typing: false,
                    range: NumericRange::NotSpecified,
                }
                .into(),
                None => ParameterDescriptor::unknown(n).into(),
            })
            .collect()
    }

    /// The answer to setting `name`: always a failure (every parameter is read-only; an
    /// undeclared one cannot be created).
    pub fn set_one(&self, name: &str) -> raw::SetParametersResult {
        raw::SetParametersResult {
            successful: false,
            reason: if self.params.contains_key(name) {
                read_only_reason(name)
            } else {
                format!("parameter `{name}` is not declared (this node accepts no new parameters)")
            },
        }
    }

    /// `SetParameters`: one failure per parameter.
    pub fn set_many(&self, params: &[raw::Parameter]) -> Vec<raw::SetParametersResult> {
        params.iter().map(|p| self.set_one(&p.name)).collect()
    }

    /// `SetParametersAtomically`: one failure for the whole request (the first parameter's
    /// reason; an empty request changes nothing and succeeds).
    pub fn set_atomically(&self, params: &[raw::Parameter]) -> raw::SetParametersResult {
        match params.first() {
            Some(p) => self.set_one(&p.name),
            None => raw::SetParametersResult {
                successful: true,
                reason: String::new(),
            },
        }
    }
}

/// Creates the six services of `node` (fully qualified name `fqn`) and serves `table` from a
/// tokio task for the life of the process. Same names, types, QoS (reliable, keep last 1) and
/// request/reply mapping (`Enhanced`) as ros2-client's own parameter services.
pub fn spawn(node: &mut Node, fqn: &str, table: ParameterTable, log: Arc<Logger>) -> Result<()> {
    let qos = QosProfile::publisher_default().history(History::KeepLast { depth: 1 });
    let name = |service: &str| {
        Name::new(fqn, service)
            .map_err(|e| Error::usage(format!("service name {fqn}/{service}: {e:?}")))
    };
    macro_rules! server {
        ($service:literal, $type:literal) => {
            node.create_server(
                ServiceMapping::Enhanced,
                &name($service)?,
                &ServiceTypeName::new("rcl_interfaces", $type),
                qos.clone(),
                qos.clone(),
            )
            .map_err(|e| Error::dds(format!("service {fqn}/{}: {e:?}", $service)))?
        };
    }
    let list = server!("list_parameters", "ListParameters");
    let get = server!("get_parameters", "GetParameters");
    let types = server!("get_parameter_types", "GetParameterTypes");
    let describe = server!("describe_parameters", "DescribeParameters");
    let set = server!("set_parameters", "SetParameters");
    let set_atomically = server!("set_parameters_atomically", "SetParametersAtomically");
    let fqn = fqn.to_string();
    tokio::spawn(async move {
        let (list, get, types, describe, set, set_atomically) =
            (list, get, types, describe, set, set_atomically);
        let list_rq = list.receive_request_stream();
        let get_rq = get.receive_request_stream();
        let types_rq = types.receive_request_stream();
        let describe_rq = describe.receive_request_stream();
        let set_rq = set.receive_request_stream();
        let set_atomically_rq = set_atomically.receive_request_stream();
        futures::pin_mut!(
            list_rq,
            get_rq,
            types_rq,
            describe_rq,
            set_rq,
            set_atomically_rq
        );
        let warn = |what: &str, e: String| {
            log.warn_limited(
                "parameter_service",
                std::time::Duration::from_secs(1),
                || format!("{fqn}/{what}: {e}"),
            )
        };
        // one request in, one reply out; a malformed request is logged and answered by
        // nothing (the client times out), as rclcpp does
        macro_rules! answer {
            ($r:expr, $server:ident, $what:literal, |$req:pat_param| $reply:expr) => {
                match $r {
                    Ok((id, $req)) => {
                        if let Err(e) = $server.async_send_response(id, $reply).await {
                            warn(concat!($what, " reply"), format!("{e:?}"));
                        }
                    }
                    Err(e) => warn(concat!($what, " request"), format!("{e:?}")),
                }
            };
        }
        loop {
            futures::select! {
                r = list_rq.select_next_some() => answer!(r, list, "list_parameters",
                    |ListParametersRequest { prefixes, depth }|
                    ListParametersResponse { result: table.list(&prefixes, depth) }),
                r = get_rq.select_next_some() => answer!(r, get, "get_parameters",
                    |GetParametersRequest { names }|
                    GetParametersResponse { values: table.get_many(&names) }),
                r = types_rq.select_next_some() => answer!(r, types, "get_parameter_types",
                    |GetParameterTypesRequest { names }|
                    GetParameterTypesResponse { values: table.types(&names) }),
                r = describe_rq.select_next_some() => answer!(r, describe, "describe_parameters",
                    |DescribeParametersRequest { names }|
                    DescribeParametersResponse { values: table.describe(&names) }),
                r = set_rq.select_next_some() => answer!(r, set, "set_parameters",
                    |SetParametersRequest { parameter }|
                    SetParametersResponse { results: table.set_many(&parameter) }),
                r = set_atomically_rq.select_next_some() => answer!(r, set_atomically,
                    "set_parameters_atomically",
                    |SetParametersRequest { parameter }|
                    SetParametersAtomicallyResponse { result: table.set_atomically(&parameter) }),
                complete => break,
            }
        }
    });
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn table() -> ParameterTable {
        ParameterTable::new([
            (
                "config".to_string(),
                ParameterValue::String("c.yaml".into()),
                "formation".into(),
            ),
            (
                "realtime".to_string(),
                ParameterValue::Boolean(false),
                "mode".into(),
            ),
            (
                "a.b".to_string(),
                ParameterValue::Integer(3),
                "nested".into(),
            ),
            (
                "a.c.d".to_string(),
                ParameterValue::Double(0.5),
                "deeper".into(),
            ),
        ])
    }

    #[test]
    fn list_follows_rclcpp_prefix_and_depth_rules() {
        let t = table();
        let all = t.list(&[], 0);
        assert_eq!(all.names, ["a.b", "a.c.d", "config", "realtime"]);
        assert_eq!(all.prefixes, ["a", "a.c"]);
        // depth 1: only names without a dot
        assert_eq!(t.list(&[], 1).names, ["config", "realtime"]);
        // depth 2: at most one dot
        assert_eq!(t.list(&[], 2).names, ["a.b", "config", "realtime"]);
        // under prefix `a`: rclcpp counts the separator after the prefix, so depth 1 lists
        // nothing below it and depth 2 one level
        assert!(t.list(&["a".into()], 1).names.is_empty());
        assert_eq!(t.list(&["a".into()], 2).names, ["a.b"]);
        assert_eq!(t.list(&["a".into()], 0).names, ["a.b", "a.c.d"]);
        assert_eq!(t.list(&["config".into()], 0).names, ["config"]);
        assert!(t.list(&["zzz".into()], 0).names.is_empty());
    }

    #[test]
    fn get_types_and_describe_answer_each_name_and_mark_undeclared() {
        let t = table();
        let names = [
            "realtime".to_string(),
            "nope".to_string(),
            "a.b".to_string(),
        ];
        let v = t.get_many(&names);
        assert_eq!(v[0].ptype, raw::ParameterType::BOOL);
        assert!(!v[0].boolean_value);
        assert_eq!(v[1].ptype, raw::ParameterType::NOT_SET);
        assert_eq!(v[2].int_value, 3);
        assert_eq!(
            t.types(&names),
            [
                raw::ParameterType::BOOL,
                raw::ParameterType::NOT_SET,
                raw::ParameterType::INTEGER
            ]
        );
        let d = t.describe(&names);
        assert!(d[0].read_only && d[0].description == "mode" && d[0].r#type == 1);
        assert_eq!(d[1].r#type, raw::ParameterType::NOT_SET);
        assert_eq!(d[2].name, "a.b");
    }

    #[test]
    fn every_set_fails_and_says_why() {
        let t = table();
        let p = |n: &str| raw::Parameter {
            name: n.to_string(),
            value: ParameterValue::String("x".into()).into(),
        };
        let r = t.set_many(&[p("config"), p("nope")]);
        assert!(!r[0].successful && r[0].reason.contains("`config` is read-only"));
        assert!(!r[1].successful && r[1].reason.contains("`nope` is not declared"));
        let a = t.set_atomically(&[p("realtime"), p("config")]);
        assert!(!a.successful && a.reason.contains("`realtime` is read-only"));
        assert!(t.set_atomically(&[]).successful);
    }
}
