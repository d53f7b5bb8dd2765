//! The DDS participant of a process: domain from `ROS_DOMAIN_ID`, and loopback-only discovery
//! when `ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST` (or `OFF`) or `ROS_LOCALHOST_ONLY=1` asks for
//! it. Neither ros2-client nor RustDDS reads these variables, so this module does.
//!
//! Loopback only means `DomainParticipantBuilder::with_only_networks([127.0.0.1])`: multicast
//! joins and sends, and the advertised unicast locators, use 127.0.0.1 only; discovery on a
//! host whose `lo` has no MULTICAST flag then goes by unicast SPDP to the first 12 participant
//! ports of the domain (at most 12 participants per host and domain), and entities of one
//! participant do not match each other. The nodes never subscribe to their own topics, so one
//! participant per process is enough. In a private network namespace whose `lo` has multicast
//! on (the tests), multicast discovery on `lo` works too and the 12-participant limit goes.

use std::net::Ipv4Addr;

use ros2_client::dds::rustdds::DomainParticipantBuilder;
use ros2_client::Context;

use crate::error::{Error, Result};

/// What the environment asks of the DDS layer.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct DdsEnv {
    /// `ROS_DOMAIN_ID` (default 0).
    pub domain_id: u16,
    /// Restrict the participant to 127.0.0.1.
    pub localhost_only: bool,
    /// Which variable decided `localhost_only` (for the start-up log).
    pub reason: String,
}

impl DdsEnv {
    /// Reads the process environment.
    pub fn from_env() -> Result<Self> {
        Self::from_vars(|k| std::env::var(k).ok())
    }

    /// Reads the variables through `get` (testable).
    pub fn from_vars(get: impl Fn(&str) -> Option<String>) -> Result<Self> {
        let domain_id = match get("ROS_DOMAIN_ID").map(|s| s.trim().to_string()) {
            None => 0,
            Some(s) if s.is_empty() => 0,
            Some(s) => match s.parse::<u16>() {
                Ok(d) if d <= 232 => d,
                _ => {
                    return Err(Error::config(format!(
                        "ROS_DOMAIN_ID=`{s}`: expected an integer 0..=232"
                    )))
                }
            },
        };
        let range = get("ROS_AUTOMATIC_DISCOVERY_RANGE")
            .map(|s| s.trim().to_ascii_uppercase())
            .filter(|s| !s.is_empty());
        let lo_only = get("ROS_LOCALHOST_ONLY").map(|s| s.trim() == "1");
        let (localhost_only, reason) = match (range.as_deref(), lo_only) {
            (_, Some(true)) => (true, "ROS_LOCALHOST_ONLY=1".to_string()),
            (Some("LOCALHOST"), _) => (true, "ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST".into()),
            (Some("OFF"), _) => (
                true,
                "ROS_AUTOMATIC_DISCOVERY_RANGE=OFF (treated as LOCALHOST: no static peers)".into(),
            ),
            (Some(r @ ("SUBNET" | "SYSTEM_DEFAULT")), _) => {
                (false, format!("ROS_AUTOMATIC_DISCOVERY_RANGE={r}"))
            }
            (Some(other), _) => {
                return Err(Error::config(format!(
                    "ROS_AUTOMATIC_DISCOVERY_RANGE=`{other}`: expected LOCALHOST, SUBNET, OFF or SYSTEM_DEFAULT"
                )))
            }
            (None, _) => (false, "default (subnet)".to_string()),
        };
        Ok(DdsEnv {
            domain_id,
            localhost_only,
            reason,
        })
    }

    /// One line for the start-up log.
    pub fn describe(&self) -> String {
        format!(
            "DDS domain {}, discovery {} ({})",
            self.domain_id,
            if self.localhost_only {
                "loopback only"
            } else {
                "all interfaces"
            },
            self.reason
        )
    }
}

/// Creates the process's one DDS participant as a ros2-client context.
pub fn create_context(env: &DdsEnv) -> Result<Context> {
    if env.localhost_only {
        let dp = DomainParticipantBuilder::new(env.domain_id)
            .with_only_networks([Ipv4Addr::LOCALHOST])
            .build()
            .map_err(|e| Error::dds(format!("creating the participant (loopback only): {e}")))?;
        Context::from_domain_participant(dp).map_err(|e| Error::dds(format!("context: {e}")))
    } else {
        Context::with_options(ros2_client::ContextOptions::new().domain_id(env.domain_id))
            .map_err(|e| Error::dds(format!("creating the participant: {e}")))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn env(vars: &[(&str, &str)]) -> Result<DdsEnv> {
        DdsEnv::from_vars(|k| {
            vars.iter()
                .find(|(n, _)| *n == k)
                .map(|(_, v)| v.to_string())
        })
    }

    #[test]
    fn variables() {
        let e = env(&[]).unwrap();
        assert_eq!((e.domain_id, e.localhost_only), (0, false));
        let e = env(&[
            ("ROS_DOMAIN_ID", "42"),
            ("ROS_AUTOMATIC_DISCOVERY_RANGE", "localhost"),
        ])
        .unwrap();
        assert_eq!((e.domain_id, e.localhost_only), (42, true));
        assert!(env(&[("ROS_LOCALHOST_ONLY", "1")]).unwrap().localhost_only);
        assert!(!env(&[("ROS_LOCALHOST_ONLY", "0")]).unwrap().localhost_only);
        assert!(
            env(&[("ROS_AUTOMATIC_DISCOVERY_RANGE", "OFF")])
                .unwrap()
                .localhost_only
        );
        assert!(
            !env(&[("ROS_AUTOMATIC_DISCOVERY_RANGE", "SUBNET")])
                .unwrap()
                .localhost_only
        );
        // the stricter one wins
        assert!(
            env(&[
                ("ROS_AUTOMATIC_DISCOVERY_RANGE", "SUBNET"),
                ("ROS_LOCALHOST_ONLY", "1")
            ])
            .unwrap()
            .localhost_only
        );
        for bad in [
            ("ROS_DOMAIN_ID", "x"),
            ("ROS_DOMAIN_ID", "300"),
            ("ROS_AUTOMATIC_DISCOVERY_RANGE", "LAN"),
        ] {
            let e = env(&[bad]).unwrap_err().to_string();
            assert!(e.contains(bad.0), "{e}");
        }
    }
}
