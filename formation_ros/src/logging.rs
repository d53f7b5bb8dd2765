//! Logging of the nodes: every line goes to stderr (`[LEVEL] [wall time] [logger]: text`, the
//! rclcpp console format) and to `/rosout` (rcl_interfaces/msg/Log) unless disabled with
//! `--ros-args --disable-rosout-logs` / `--disable-stdout-logs`. The logger name is rclcpp's:
//! the node's namespace and name joined by dots (`fleet.agent_3`).
//!
//! Messages about bad input are rate limited per key ([`Logger::warn_limited`]): at most one
//! line per period, the next one says how many were suppressed, so a flood of bad messages
//! neither fills the log nor slows the loop.

use std::collections::BTreeMap;
use std::sync::Mutex;
use std::time::{Duration, Instant};

use ros2_client::ros2::LogLevel;
use ros2_client::{NodeLoggingHandle, RosoutRaw};

/// A node's logger.
pub struct Logger {
    name: String,
    rosout: Option<NodeLoggingHandle>,
    min: LogLevel,
    stderr: bool,
    limits: Mutex<BTreeMap<String, (Instant, u64)>>,
}

/// Parses a `--log-level` name.
pub fn level(name: &str) -> LogLevel {
    match name {
        "debug" => LogLevel::Debug,
        "warn" => LogLevel::Warn,
        "error" => LogLevel::Error,
        "fatal" => LogLevel::Fatal,
        _ => LogLevel::Info,
    }
}

fn label(l: LogLevel) -> &'static str {
    match l {
        LogLevel::Debug => "DEBUG",
        LogLevel::Info => "INFO",
        LogLevel::Warn => "WARN",
        LogLevel::Error => "ERROR",
        LogLevel::Fatal => "FATAL",
    }
}

/// rclcpp's logger name of node `name` in `namespace`.
pub fn logger_name(namespace: &str, name: &str) -> String {
    let ns: Vec<&str> = namespace.split('/').filter(|t| !t.is_empty()).collect();
    if ns.is_empty() {
        name.to_string()
    } else {
        format!("{}.{name}", ns.join("."))
    }
}

impl Logger {
    /// A logger named `name`, publishing to `/rosout` through `rosout` if given.
    pub fn new(name: &str, rosout: Option<NodeLoggingHandle>, min: LogLevel, stderr: bool) -> Self {
        Logger {
            name: name.to_string(),
            rosout,
            min,
            stderr,
            limits: Mutex::new(BTreeMap::new()),
        }
    }

    /// A stderr-only logger (before the node exists).
    pub fn console(name: &str) -> Self {
        Logger::new(name, None, LogLevel::Info, true)
    }

    /// The logger name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Logs `msg` at `level`.
    pub fn log(&self, level: LogLevel, msg: &str) {
        if level < self.min {
            return;
        }
        if self.stderr {
            let now = std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .unwrap_or_default();
            // one write per line: eprintln! writes each piece of the format on its own (ten
            // system calls a line, measured), and lines of processes sharing a terminal or
            // a pipe could interleave
            let line = format!(
                "[{}] [{}.{:09}] [{}]: {msg}\n",
                label(level),
                now.as_secs(),
                now.subsec_nanos(),
                self.name
            );
            let _ = std::io::Write::write_all(&mut std::io::stderr().lock(), line.as_bytes());
        }
        if let Some(h) = &self.rosout {
            h.rosout_raw(
                ros2_client::builtin_interfaces::Time::now(),
                level,
                &self.name,
                msg,
                file!(),
                "<node>",
                line!(),
            );
        }
    }

    /// Debug line.
    pub fn debug(&self, msg: &str) {
        self.log(LogLevel::Debug, msg)
    }
    /// Info line.
    pub fn info(&self, msg: &str) {
        self.log(LogLevel::Info, msg)
    }
    /// Warning line.
    pub fn warn(&self, msg: &str) {
        self.log(LogLevel::Warn, msg)
    }
    /// Error line.
    pub fn error(&self, msg: &str) {
        self.log(LogLevel::Error, msg)
    }

    /// A warning rate limited per `key`: at most one line per `period`; the message is built
    /// only when it is printed, and says how many were suppressed since the last one.
    /// Says what a step machine's [`crate::machine::Action::Log`] asks for: a rate-limited
    /// warning (one per second per reason) or a line said once.
    pub fn machine(
        &self,
        level: crate::machine::Level,
        limit: Option<crate::reason::Reason>,
        text: String,
    ) {
        match (level, limit) {
            (crate::machine::Level::Info, _) => self.info(&text),
            (crate::machine::Level::Warn, None) => self.warn(&text),
            (crate::machine::Level::Warn, Some(r)) => {
                self.warn_limited(r.key(), Duration::from_secs(1), || text)
            }
        }
    }

    /// A warning at most once per `period` per `key` (with the count of the suppressed ones).
    pub fn warn_limited(&self, key: &str, period: Duration, msg: impl FnOnce() -> String) {
        let suppressed = {
            let mut limits = self.limits.lock().unwrap_or_else(|e| e.into_inner());
            let now = Instant::now();
            match limits.get_mut(key) {
                Some((last, count)) if now.duration_since(*last) < period => {
                    *count += 1;
                    return;
                }
                Some((last, count)) => {
                    let c = *count;
                    *last = now;
                    *count = 0;
                    c
                }
                None => {
                    limits.insert(key.to_string(), (now, 0));
                    0
                }
            }
        };
        let text = if suppressed > 0 {
            format!("{} ({suppressed} similar suppressed)", msg())
        } else {
            msg()
        };
        self.warn(&text);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_and_levels() {
        assert_eq!(logger_name("/", "pilot"), "pilot");
        assert_eq!(logger_name("/fleet/a", "agent_3"), "fleet.a.agent_3");
        assert_eq!(level("debug"), LogLevel::Debug);
        assert_eq!(level("whatever"), LogLevel::Info);
        let l = Logger::new("t", None, LogLevel::Error, false);
        for _ in 0..3 {
            l.warn_limited("k", Duration::from_secs(60), || "x".into());
        }
        assert_eq!(l.limits.lock().unwrap()["k"].1, 2);
    }
}
