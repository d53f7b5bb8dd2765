//! The ROS 2 command-line convention: everything between `--ros-args` and `--` (or the end) is
//! for the ROS layer, the rest is the program's own. So a ROS 2 launch file can start the nodes
//! as it starts any rclcpp node:
//!
//! ```text
//! agent_node --agent 3 --ros-args -r __ns:=/fleet -r __node:=controller \
//!     -p gains:=config/gains_paper.yaml --params-file params.yaml --log-level debug
//! ```
//!
//! Recognised inside `--ros-args`: `-r/--remap [node:]from:=to` (`__ns`, `__node`/`__name`, or
//! a topic name), `-p/--param name:=value`, `--params-file FILE`, `--log-level [name:=]LEVEL`,
//! `-e/--enclave X` (the DDS Security enclave, [`crate::context`]), `--enable-/--disable-rosout-logs`,
//! `--enable-/--disable-stdout-logs`, `--enable-/--disable-external-lib-logs`,
//! `--log-file-name X` (accepted, unused). Anything else is an error, as with rcl.

use crate::error::{Error, Result};
use crate::params::{parse_value, ParamValue};

/// One `-r` rule.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Remap {
    /// Only for the node of this name (the `node:` prefix), if given.
    pub node: Option<String>,
    /// Left side (`__ns`, `__node`, or a topic name).
    pub from: String,
    /// Right side.
    pub to: String,
}

/// The ROS part of a command line.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct RosArgs {
    /// `-r` rules in order.
    pub remaps: Vec<Remap>,
    /// `-p` assignments in order.
    pub params: Vec<(String, ParamValue)>,
    /// `--params-file` paths in order.
    pub params_files: Vec<String>,
    /// `--log-level` (global), lower case (`debug`, `info`, `warn`, `error`, `fatal`).
    pub log_level: Option<String>,
    /// Whether logging to `/rosout` is on (default on).
    pub rosout_logs: bool,
    /// Whether logging to stderr is on (default on).
    pub stdout_logs: bool,
    /// `-e/--enclave` (the DDS Security enclave), if given (the last one wins).
    pub enclave: Option<String>,
    /// Whether `--ros-args` appeared at all.
    pub present: bool,
}

/// A split command line.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct CommandLine {
    /// The program's own arguments, in order (without argv[0]).
    pub own: Vec<String>,
    /// The ROS arguments.
    pub ros: RosArgs,
}

fn split_assignment(s: &str, flag: &str) -> Result<(String, String)> {
    match s.split_once(":=") {
        Some((a, b)) if !a.is_empty() => Ok((a.to_string(), b.to_string())),
        _ => Err(Error::usage(format!(
            "--ros-args {flag} `{s}`: expected `name:=value`"
        ))),
    }
}

const LEVELS: [&str; 5] = ["debug", "info", "warn", "error", "fatal"];

impl CommandLine {
    /// Splits `args` (without argv[0]).
    pub fn parse<I, S>(args: I) -> Result<Self>
    where
        I: IntoIterator<Item = S>,
        S: Into<String>,
    {
        let args: Vec<String> = args.into_iter().map(Into::into).collect();
        let mut out = CommandLine {
            own: Vec::new(),
            ros: RosArgs {
                rosout_logs: true,
                stdout_logs: true,
                ..RosArgs::default()
            },
        };
        let mut i = 0;
        let mut in_ros = false;
        let need = |i: usize, flag: &str| -> Result<String> {
            args.get(i + 1)
                .cloned()
                .ok_or_else(|| Error::usage(format!("--ros-args {flag}: missing its argument")))
        };
        while i < args.len() {
            let a = args[i].as_str();
            if a == "--ros-args" {
                in_ros = true;
                out.ros.present = true;
                i += 1;
                continue;
            }
            if !in_ros {
                out.own.push(args[i].clone());
                i += 1;
                continue;
            }
            match a {
                "--" => in_ros = false,
                "-r" | "--remap" => {
                    let rule = need(i, a)?;
                    i += 1;
                    let (lhs, to) = split_assignment(&rule, a)?;
                    // `node:from` — but not the `:` of a `:=`
                    let (node, from) = match lhs.split_once(':') {
                        Some((n, f)) if !n.is_empty() && !f.is_empty() => {
                            (Some(n.to_string()), f.to_string())
                        }
                        _ => (None, lhs),
                    };
                    if from == "__ns" && !to.starts_with('/') {
                        return Err(Error::usage(format!(
                            "--ros-args -r {rule}: a namespace must be absolute (start with `/`)"
                        )));
                    }
                    out.ros.remaps.push(Remap { node, from, to });
                }
                "-p" | "--param" => {
                    let p = need(i, a)?;
                    i += 1;
                    let (name, value) = split_assignment(&p, a)?;
                    let v = parse_value(&value, &format!("--ros-args -p {name}"))?;
                    out.ros.params.push((name, v));
                }
                "--params-file" => {
                    out.ros.params_files.push(need(i, a)?);
                    i += 1;
                }
                "--log-level" => {
                    let l = need(i, a)?;
                    i += 1;
                    // `name:=level` sets one logger's level: applied globally here
                    let level = match l.split_once(":=") {
                        Some((_, lv)) => lv.to_string(),
                        None => l.clone(),
                    }
                    .to_ascii_lowercase();
                    if !LEVELS.contains(&level.as_str()) {
                        return Err(Error::usage(format!(
                            "--ros-args --log-level `{l}`: expected one of {LEVELS:?}"
                        )));
                    }
                    out.ros.log_level = Some(level);
                }
                "-e" | "--enclave" => {
                    out.ros.enclave = Some(need(i, a)?);
                    i += 1;
                }
                "--log-file-name" => {
                    need(i, a)?;
                    i += 1;
                }
                "--enable-rosout-logs" => out.ros.rosout_logs = true,
                "--disable-rosout-logs" => out.ros.rosout_logs = false,
                "--enable-stdout-logs" => out.ros.stdout_logs = true,
                "--disable-stdout-logs" => out.ros.stdout_logs = false,
                "--enable-external-lib-logs" | "--disable-external-lib-logs" => {}
                other => {
                    return Err(Error::usage(format!(
                        "unknown ROS argument `{other}` after --ros-args (known: -r, -p, \
                         --params-file, --log-level, -e, --enable/--disable-rosout-logs, \
                         --enable/--disable-stdout-logs)"
                    )))
                }
            }
            i += 1;
        }
        Ok(out)
    }

    /// The command line of this process.
    pub fn from_env() -> Result<Self> {
        Self::parse(std::env::args().skip(1))
    }
}

impl RosArgs {
    /// The namespace set by `-r __ns:=` (for node `node`, default base name), or `/`.
    pub fn namespace(&self, node: &str) -> String {
        self.remap_value("__ns", node)
            .unwrap_or_else(|| "/".to_string())
    }

    /// The node name set by `-r __node:=` / `-r __name:=` for a node whose own name is `node`.
    pub fn node_name(&self, node: &str) -> Option<String> {
        self.remap_value("__node", node)
            .or_else(|| self.remap_value("__name", node))
    }

    fn remap_value(&self, key: &str, node: &str) -> Option<String> {
        self.remaps
            .iter()
            .rev()
            .find(|r| r.from == key && r.node.as_deref().is_none_or(|n| n == node))
            .map(|r| r.to.clone())
    }

    /// The topic name after remapping: the first rule whose left side is `topic` (absolute, or
    /// relative to `namespace`) and that applies to `node` wins, as in rcl.
    pub fn remap_topic(&self, topic: &str, node: &str, namespace: &str) -> String {
        let abs = |name: &str| -> String {
            if name.starts_with('/') {
                name.to_string()
            } else if namespace == "/" {
                format!("/{name}")
            } else {
                format!("{namespace}/{name}")
            }
        };
        for r in &self.remaps {
            if r.from.starts_with("__") || r.node.as_deref().is_some_and(|n| n != node) {
                continue;
            }
            if abs(&r.from) == topic {
                return abs(&r.to);
            }
        }
        topic.to_string()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cl(s: &str) -> Result<CommandLine> {
        CommandLine::parse(s.split_whitespace())
    }

    #[test]
    fn own_and_ros_arguments_are_split() {
        let c = cl(
            "--agent 3 --ros-args -r __ns:=/fleet -p gains:=g.yaml --params-file p.yaml \
                    -- --realtime --ros-args --log-level DEBUG",
        )
        .unwrap();
        assert_eq!(c.own, ["--agent", "3", "--realtime"]);
        assert!(c.ros.present);
        assert_eq!(c.ros.namespace("agent_3"), "/fleet");
        assert_eq!(
            c.ros.params,
            [("gains".to_string(), ParamValue::String("g.yaml".into()))]
        );
        assert_eq!(c.ros.params_files, ["p.yaml"]);
        assert_eq!(c.ros.log_level.as_deref(), Some("debug"));
        let plain = cl("--agent 3").unwrap();
        assert!(!plain.ros.present);
        assert_eq!(plain.ros.namespace("x"), "/");
    }

    #[test]
    fn node_name_remaps_with_and_without_node_prefix() {
        let c = cl("--ros-args -r __node:=controller -r pilot:__node:=leader --remap __ns:=/a")
            .unwrap();
        assert_eq!(c.ros.node_name("agent_3").as_deref(), Some("controller"));
        assert_eq!(c.ros.node_name("pilot").as_deref(), Some("leader"));
        assert_eq!(c.ros.namespace("pilot"), "/a");
        let c = cl("--ros-args -r __name:=n2").unwrap();
        assert_eq!(c.ros.node_name("x").as_deref(), Some("n2"));
    }

    #[test]
    fn topic_remaps() {
        let c = cl(
            "--ros-args -r /formation/steering:=/f2/steering -r plant_sim:/clock:=/c2 \
                    -r cmd:=/agent_1/u",
        )
        .unwrap();
        assert_eq!(
            c.ros.remap_topic("/formation/steering", "agent_1", "/"),
            "/f2/steering"
        );
        assert_eq!(c.ros.remap_topic("/clock", "plant_sim", "/"), "/c2");
        assert_eq!(c.ros.remap_topic("/clock", "pilot", "/"), "/clock");
        assert_eq!(c.ros.remap_topic("/cmd", "x", "/"), "/agent_1/u");
        assert_eq!(c.ros.remap_topic("/ns/cmd", "x", "/ns"), "/agent_1/u");
    }

    #[test]
    fn parameter_values_are_typed() {
        let c = cl("--ros-args -p duration:=60 -p realtime:=true -p dt:=0.01 -p agents:=[1,2]")
            .unwrap();
        assert_eq!(
            c.ros.params,
            [
                ("duration".to_string(), ParamValue::Integer(60)),
                ("realtime".to_string(), ParamValue::Bool(true)),
                ("dt".to_string(), ParamValue::Double(0.01)),
                ("agents".to_string(), ParamValue::IntegerArray(vec![1, 2])),
            ]
        );
    }

    #[test]
    fn errors_are_usage_errors() {
        for bad in [
            "--ros-args -p novalue",
            "--ros-args -p",
            "--ros-args -r __ns:=relative",
            "--ros-args --log-level loud",
            "--ros-args --bogus",
            "--ros-args -r x",
        ] {
            let e = cl(bad).unwrap_err();
            assert_eq!(e.exit_code(), 2, "{bad}: {e}");
        }
        let e = cl("--ros-args --bogus").unwrap_err().to_string();
        assert!(e.contains("--bogus"), "{e}");
    }

    #[test]
    fn flags_after_double_dash_are_own_and_stdout_switches() {
        let c =
            cl("--ros-args --disable-rosout-logs --disable-stdout-logs -e /x -- --out d").unwrap();
        assert!(!c.ros.rosout_logs && !c.ros.stdout_logs);
        assert_eq!(c.own, ["--out", "d"]);
    }
}
