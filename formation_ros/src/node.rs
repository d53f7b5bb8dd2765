//! A ROS 2 node of this project: name and namespace from `--ros-args -r`, settings declared as
//! read-only parameters (served by [`crate::param_services`], not by ros2-client's spinner), a
//! logger, and typed publishers/subscriptions on topic names resolved in the node's namespace
//! (relative names) and remapped by `-r FROM:=TO`.

use std::sync::Arc;

use formation_msgs::RosMessage;
use futures::StreamExt;
use ros2_client::{
    Context, MessageTypeName, Name, Node, NodeName, NodeOptions, Publisher, QosProfile,
    Subscription,
};

use crate::error::{Error, Result};
use crate::logging::{self, Logger};
use crate::param_services::{self, ParameterTable};
use crate::params::ParamValue;
use crate::ros_args::RosArgs;
use crate::settings::Settings;
use crate::topics;

/// Namespace and name of a node whose own name is `default_name`, after `-r __ns:=` and
/// `-r __node:=`.
pub fn identity(ros: &RosArgs, default_name: &str) -> (String, String) {
    let ns = ros.namespace(default_name);
    let name = ros
        .node_name(default_name)
        .unwrap_or_else(|| default_name.to_string());
    (ns, name)
}

/// Fully qualified name of `name` in `namespace`.
pub fn fqn(namespace: &str, name: &str) -> String {
    if namespace == "/" {
        format!("/{name}")
    } else {
        format!("{namespace}/{name}")
    }
}

/// A node with its logger.
pub struct RosNode {
    /// The ros2-client node.
    pub node: Node,
    /// Its logger (stderr + /rosout).
    pub log: Arc<Logger>,
    name: String,
    namespace: String,
    ros: RosArgs,
    parameters: ParameterTable,
}

impl RosNode {
    /// Creates node `name` in `namespace` on `ctx`, with every setting (and `extra`) declared as
    /// a read-only parameter.
    pub fn new(
        ctx: &Context,
        namespace: &str,
        name: &str,
        ros: &RosArgs,
        settings: &Settings,
        extra: &[(&str, ParamValue)],
    ) -> Result<Self> {
        let node_name = NodeName::new(namespace, name).map_err(|e| {
            Error::usage(format!(
                "node name `{name}` in namespace `{namespace}` is not a valid ROS 2 name: {e:?}"
            ))
        })?;
        let options = NodeOptions::new().enable_rosout(ros.rosout_logs);
        let node = ctx
            .new_node(node_name, options)
            .map_err(|e| Error::dds(format!("creating node {}: {e:?}", fqn(namespace, name))))?;
        let level = logging::level(ros.log_level.as_deref().unwrap_or("info"));
        let log = Arc::new(Logger::new(
            &logging::logger_name(namespace, name),
            ros.rosout_logs.then(|| node.logging_handle()),
            level,
            ros.stdout_logs,
        ));
        Ok(RosNode {
            node,
            log,
            name: name.to_string(),
            namespace: namespace.to_string(),
            ros: ros.clone(),
            parameters: settings.parameters(extra),
        })
    }

    /// Fully qualified node name.
    pub fn fqn(&self) -> String {
        fqn(&self.namespace, &self.name)
    }

    /// The node's namespace (`/` or `/team_a`).
    pub fn namespace(&self) -> &str {
        &self.namespace
    }

    /// The fully resolved topic name: a relative `topic` in the node's namespace
    /// ([`topics::resolve`]), then `-r` remapping.
    pub fn resolve(&self, topic: &str) -> String {
        let absolute = topics::resolve(&self.namespace, topic);
        self.ros.remap_topic(&absolute, &self.name, &self.namespace)
    }

    /// Frame id of `name` (`agent_1`, `formation`) in the node's namespace ([`topics::frame`]).
    pub fn frame(&self, name: &str) -> String {
        topics::frame(&self.namespace, name)
    }

    fn topic<T: RosMessage>(
        &self,
        topic: &str,
        qos: &QosProfile,
    ) -> Result<ros2_client::dds::rustdds::Topic> {
        let resolved = self.resolve(topic);
        let (ns, base) = topics::split(&resolved);
        let name = Name::new(&ns, &base)
            .map_err(|e| Error::usage(format!("topic name `{resolved}`: {e:?}")))?;
        self.node
            .create_topic(&name, MessageTypeName::new(T::PACKAGE, T::NAME), qos)
            .map_err(|e| Error::dds(format!("topic {resolved}: {e:?}")))
    }

    /// A publisher of `T` on `topic` with `qos`.
    pub fn publisher<T: RosMessage>(
        &mut self,
        topic: &str,
        qos: QosProfile,
    ) -> Result<Publisher<T>> {
        let t = self.topic::<T>(topic, &qos)?;
        self.node
            .create_publisher(&t, Some(qos))
            .map_err(|e| Error::dds(format!("publisher on {}: {e:?}", self.resolve(topic))))
    }

    /// A subscription to `T` on `topic` with `qos`.
    pub fn subscription<T: RosMessage + 'static>(
        &mut self,
        topic: &str,
        qos: QosProfile,
    ) -> Result<Subscription<T>> {
        let t = self.topic::<T>(topic, &qos)?;
        self.node
            .create_subscription(&t, Some(qos))
            .map_err(|e| Error::dds(format!("subscription to {}: {e:?}", self.resolve(topic))))
    }

    /// Starts the node's parameter services (`ros2 param ...`) as a tokio task.
    pub fn spawn_parameter_services(&mut self) -> Result<()> {
        let fqn = self.fqn();
        param_services::spawn(
            &mut self.node,
            &fqn,
            std::mem::take(&mut self.parameters),
            self.log.clone(),
        )
    }
}

/// Forwards every sample of `sub` into `tx` as `wrap(Ok(msg))`, and every sample that could
/// not be read (malformed CDR) as `wrap(Err(reason))`, from a tokio task that owns `sub`. Ends
/// when the receiver is dropped.
pub fn forward<T, E, F>(sub: Subscription<T>, tx: tokio::sync::mpsc::UnboundedSender<E>, wrap: F)
where
    T: RosMessage + Send + Sync + 'static,
    E: Send + 'static,
    F: Fn(std::result::Result<T, String>) -> E + Send + 'static,
{
    tokio::spawn(async move {
        let stream = sub.async_stream();
        futures::pin_mut!(stream);
        while let Some(r) = stream.next().await {
            let item = wrap(r.map(|(m, _info)| m).map_err(|e| e.to_string()));
            if tx.send(item).is_err() {
                break;
            }
        }
    });
}

/// Like [`forward`], with the GUID of the writer that sent each sample (DDS `MessageInfo`):
/// `wrap(Ok((msg, writer)))`.
pub fn forward_with_writer<T, E, F>(
    sub: Subscription<T>,
    tx: tokio::sync::mpsc::UnboundedSender<E>,
    wrap: F,
) where
    T: RosMessage + Send + Sync + 'static,
    E: Send + 'static,
    F: Fn(std::result::Result<(T, [u8; 16]), String>) -> E + Send + 'static,
{
    tokio::spawn(async move {
        let stream = sub.async_stream();
        futures::pin_mut!(stream);
        while let Some(r) = stream.next().await {
            let item = wrap(
                r.map(|(m, info)| (m, info.publisher_gid().to_bytes16()))
                    .map_err(|e| e.to_string()),
            );
            if tx.send(item).is_err() {
                break;
            }
        }
    });
}

/// Like [`forward`], but every sample goes to every sender of `txs` (as `wrap(sample)` each):
/// one DDS reader feeding several consumers of one process. Ends when every receiver is
/// dropped.
///
/// Why: RustDDS dispatches each received DATA (and its piggybacked HEARTBEAT) to every matching
/// reader of the participant, and every reliable reader answers each HEARTBEAT with its own
/// ACKNACK. A process hosting K agents with one reader of `/formation/steering` each therefore
/// handled, decoded and acknowledged each steering command K times; with one shared reader
/// it does so once.
pub fn forward_all<T, E, F>(
    sub: Subscription<T>,
    mut txs: Vec<tokio::sync::mpsc::UnboundedSender<E>>,
    wrap: F,
) where
    T: RosMessage + Clone + Send + Sync + 'static,
    E: Send + 'static,
    F: Fn(std::result::Result<T, String>) -> E + Send + 'static,
{
    tokio::spawn(async move {
        let stream = sub.async_stream();
        futures::pin_mut!(stream);
        while let Some(r) = stream.next().await {
            let r = r.map(|(m, _info)| m).map_err(|e| e.to_string());
            txs.retain(|tx| tx.send(wrap(r.clone())).is_ok());
            if txs.is_empty() {
                break;
            }
        }
    });
}
