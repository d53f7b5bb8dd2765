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
//!
//! DDS Security (SROS2's conventions, rmw_dds_common's file names): `ROS_SECURITY_ENABLE=true`
//! turns it on, `ROS_SECURITY_KEYSTORE=DIR` names the keystore, `ROS_SECURITY_STRATEGY=Enforce`
//! makes a missing enclave fatal (`Permissive`, the default as in rcl, runs unsecured with a
//! warning). The enclave is `ROS_SECURITY_ENCLAVE_OVERRIDE`, else `--ros-args --enclave /NAME`,
//! else `/`; its files are `DIR/enclaves/NAME/{identity_ca.cert.pem, cert.pem, key.pem,
//! permissions_ca.cert.pem, governance.p7s, permissions.p7s}` (`scripts/make_keystore.sh`). The
//! enclave is the identity of the process's one DDS participant: a process hosting several
//! agents has one enclave for all of them. [`DdsEnv::from_vars`] only parses; the files are
//! looked at in [`create_context`], which names the variable and the file that is wrong.

use std::net::Ipv4Addr;
use std::path::{Path, PathBuf};

use ros2_client::dds::rustdds::{DomainParticipantBuilder, DomainParticipantSecurityConfigFiles};
use ros2_client::Context;

use crate::error::{Error, Result};
use crate::ros_args::CommandLine;

/// `ROS_SECURITY_STRATEGY`: what a node does when its enclave's files are missing.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SecurityStrategy {
    /// Refuse to start (`Enforce`).
    Enforce,
    /// Start unsecured, with a warning (`Permissive`; rcl's default).
    Permissive,
}

/// DDS Security as the environment asks for it (`ROS_SECURITY_ENABLE=true`): parsed, not yet
/// looked up on disk ([`SecurityEnv::files`] does).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SecurityEnv {
    /// `ROS_SECURITY_STRATEGY`.
    pub strategy: SecurityStrategy,
    /// `ROS_SECURITY_KEYSTORE`, if set.
    pub keystore: Option<PathBuf>,
    /// The enclave name, absolute (`/formation/pilot`).
    pub enclave: String,
    /// Where the enclave name came from (for messages).
    pub enclave_from: &'static str,
}

/// The files of one enclave, all present.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct EnclaveFiles {
    /// The enclave's directory (`KEYSTORE/enclaves/NAME`).
    pub dir: PathBuf,
}

/// The files an enclave must hold (rmw_dds_common's names, which RustDDS's
/// `with_ros_default_names` reads).
pub const ENCLAVE_FILES: [&str; 6] = [
    "identity_ca.cert.pem",
    "cert.pem",
    "key.pem",
    "permissions_ca.cert.pem",
    "governance.p7s",
    "permissions.p7s",
];

impl SecurityEnv {
    /// The enclave's directory and files: `Ok(None)` when they are missing under `Permissive`
    /// (after a warning on stderr), an error naming the variable and the file under `Enforce`.
    pub fn files(&self) -> Result<Option<EnclaveFiles>> {
        match self.lookup() {
            Ok(f) => Ok(Some(f)),
            Err(why) => match self.strategy {
                SecurityStrategy::Enforce => Err(Error::config(format!(
                    "ROS_SECURITY_ENABLE=true, ROS_SECURITY_STRATEGY=Enforce: {why}"
                ))),
                SecurityStrategy::Permissive => {
                    eprintln!(
                        "WARNING: ROS_SECURITY_ENABLE=true but {why}; ROS_SECURITY_STRATEGY is \
                         Permissive, so this node runs WITHOUT DDS Security (set \
                         ROS_SECURITY_STRATEGY=Enforce to refuse)"
                    );
                    Ok(None)
                }
            },
        }
    }

    fn lookup(&self) -> std::result::Result<EnclaveFiles, String> {
        let ks = self
            .keystore
            .as_ref()
            .ok_or_else(|| "ROS_SECURITY_KEYSTORE is not set".to_string())?;
        if !ks.is_dir() {
            return Err(format!(
                "ROS_SECURITY_KEYSTORE=`{}`: no such directory",
                ks.display()
            ));
        }
        let dir = enclave_dir(ks, &self.enclave);
        if !dir.is_dir() {
            return Err(format!(
                "enclave `{}` ({}): no directory `{}` in ROS_SECURITY_KEYSTORE=`{}` \
                 (scripts/make_keystore.sh makes one)",
                self.enclave,
                self.enclave_from,
                dir.display(),
                ks.display()
            ));
        }
        for f in ENCLAVE_FILES {
            let p = dir.join(f);
            if !p.is_file() {
                return Err(format!(
                    "enclave `{}` ({}): `{}` is missing (ROS_SECURITY_KEYSTORE=`{}`)",
                    self.enclave,
                    self.enclave_from,
                    p.display(),
                    ks.display()
                ));
            }
        }
        Ok(EnclaveFiles { dir })
    }
}

/// `KEYSTORE/enclaves/NAME` of the enclave `/NAME`.
pub fn enclave_dir(keystore: &Path, enclave: &str) -> PathBuf {
    keystore
        .join("enclaves")
        .join(enclave.trim_start_matches('/'))
}

/// What the environment asks of the DDS layer.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct DdsEnv {
    /// `ROS_DOMAIN_ID` (default 0).
    pub domain_id: u16,
    /// Restrict the participant to 127.0.0.1.
    pub localhost_only: bool,
    /// Which variable decided `localhost_only` (for the start-up log).
    pub reason: String,
    /// DDS Security, if `ROS_SECURITY_ENABLE=true`.
    pub security: Option<SecurityEnv>,
}

impl DdsEnv {
    /// Reads the process environment, and the enclave from `--ros-args --enclave`.
    pub fn from_env() -> Result<Self> {
        let enclave = CommandLine::from_env()?.ros.enclave;
        Self::from_vars_and_enclave(|k| std::env::var(k).ok(), enclave)
    }

    /// Reads the variables through `get` (testable), without an `--enclave` argument.
    pub fn from_vars(get: impl Fn(&str) -> Option<String>) -> Result<Self> {
        Self::from_vars_and_enclave(get, None)
    }

    /// Reads the variables through `get`, with the `--ros-args --enclave` argument if any.
    pub fn from_vars_and_enclave(
        get: impl Fn(&str) -> Option<String>,
        enclave_arg: Option<String>,
    ) -> Result<Self> {
        let security = security_from_vars(&get, enclave_arg)?;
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
            security,
        })
    }

    /// One line for the start-up log.
    pub fn describe(&self) -> String {
        format!(
            "DDS domain {}, discovery {} ({}), DDS Security {}",
            self.domain_id,
            if self.localhost_only {
                "loopback only"
            } else {
                "all interfaces"
            },
            self.reason,
            match &self.security {
                None => "off".to_string(),
                Some(s) => format!("on (enclave {}, {:?})", s.enclave, s.strategy),
            }
        )
    }
}

fn security_from_vars(
    get: &impl Fn(&str) -> Option<String>,
    enclave_arg: Option<String>,
) -> Result<Option<SecurityEnv>> {
    let var = |k: &str| {
        get(k)
            .map(|s| s.trim().to_string())
            .filter(|s| !s.is_empty())
    };
    match var("ROS_SECURITY_ENABLE").as_deref() {
        None | Some("false") => return Ok(None),
        Some("true") => {}
        Some(other) => {
            return Err(Error::config(format!(
                "ROS_SECURITY_ENABLE=`{other}`: expected `true` or `false` (as rcl, only \
                 `true` enables DDS Security; refusing to guess)"
            )))
        }
    }
    let strategy = match var("ROS_SECURITY_STRATEGY") {
        None => SecurityStrategy::Permissive,
        Some(s) if s.eq_ignore_ascii_case("enforce") => SecurityStrategy::Enforce,
        Some(s) if s.eq_ignore_ascii_case("permissive") => SecurityStrategy::Permissive,
        Some(other) => {
            return Err(Error::config(format!(
                "ROS_SECURITY_STRATEGY=`{other}`: expected Enforce or Permissive"
            )))
        }
    };
    let (enclave, enclave_from) = match (var("ROS_SECURITY_ENCLAVE_OVERRIDE"), enclave_arg) {
        (Some(e), _) => (e, "ROS_SECURITY_ENCLAVE_OVERRIDE"),
        (None, Some(e)) => (e, "--ros-args --enclave"),
        (None, None) => ("/".to_string(), "the default enclave"),
    };
    if !enclave.starts_with('/') || enclave.split('/').any(|c| c == "..") {
        return Err(Error::config(format!(
            "enclave `{enclave}` ({enclave_from}): expected an absolute name such as \
             /formation/pilot"
        )));
    }
    Ok(Some(SecurityEnv {
        strategy,
        keystore: var("ROS_SECURITY_KEYSTORE").map(PathBuf::from),
        enclave,
        enclave_from,
    }))
}

/// Creates the process's one DDS participant as a ros2-client context, secured with the
/// enclave's files when `env.security` asks for it (and they are there, or `Enforce`).
pub fn create_context(env: &DdsEnv) -> Result<Context> {
    let mut b = DomainParticipantBuilder::new(env.domain_id);
    if env.localhost_only {
        b = b.with_only_networks([Ipv4Addr::LOCALHOST]);
    }
    let files = match &env.security {
        Some(s) => s.files()?,
        None => None,
    };
    if let Some(f) = &files {
        // rmw_dds_common's names; keys are unencrypted PKCS#8 (no password)
        b = b.builtin_security(
            DomainParticipantSecurityConfigFiles::with_ros_default_names(&f.dir, String::new()),
        );
    }
    let dp = b.build().map_err(|e| match &files {
        Some(f) => Error::dds(format!(
            "creating the secured participant with the enclave `{}` (ROS_SECURITY_KEYSTORE): {e}",
            f.dir.display()
        )),
        None => Error::dds(format!("creating the participant: {e}")),
    })?;
    Context::from_domain_participant(dp).map_err(|e| Error::dds(format!("context: {e}")))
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

    #[test]
    fn security_variables() {
        assert_eq!(env(&[]).unwrap().security, None);
        assert_eq!(
            env(&[("ROS_SECURITY_ENABLE", "false")]).unwrap().security,
            None
        );
        let s = env(&[
            ("ROS_SECURITY_ENABLE", "true"),
            ("ROS_SECURITY_STRATEGY", "Enforce"),
            ("ROS_SECURITY_KEYSTORE", "/ks"),
        ])
        .unwrap()
        .security
        .unwrap();
        assert_eq!(s.strategy, SecurityStrategy::Enforce);
        assert_eq!(s.keystore.as_deref(), Some(Path::new("/ks")));
        assert_eq!(s.enclave, "/");
        // rcl's default strategy
        let s = env(&[("ROS_SECURITY_ENABLE", "true")])
            .unwrap()
            .security
            .unwrap();
        assert_eq!(s.strategy, SecurityStrategy::Permissive);
        // the override wins over --enclave, which wins over `/`
        let get = |k: &str| match k {
            "ROS_SECURITY_ENABLE" => Some("true".to_string()),
            "ROS_SECURITY_ENCLAVE_OVERRIDE" => Some("/o".to_string()),
            _ => None,
        };
        let e = DdsEnv::from_vars_and_enclave(get, Some("/a".into())).unwrap();
        assert_eq!(e.security.unwrap().enclave, "/o");
        let get = |k: &str| (k == "ROS_SECURITY_ENABLE").then(|| "true".to_string());
        let e = DdsEnv::from_vars_and_enclave(get, Some("/a".into())).unwrap();
        assert_eq!(e.security.unwrap().enclave, "/a");
        for bad in [
            vec![("ROS_SECURITY_ENABLE", "1")],
            vec![
                ("ROS_SECURITY_ENABLE", "true"),
                ("ROS_SECURITY_STRATEGY", "strict"),
            ],
            vec![
                ("ROS_SECURITY_ENABLE", "true"),
                ("ROS_SECURITY_ENCLAVE_OVERRIDE", "rel"),
            ],
            vec![
                ("ROS_SECURITY_ENABLE", "true"),
                ("ROS_SECURITY_ENCLAVE_OVERRIDE", "/../x"),
            ],
        ] {
            let e = env(&bad).unwrap_err().to_string();
            assert!(e.contains(bad.last().unwrap().0), "{e}");
        }
    }

    /// Enforce with a missing keystore, enclave or file fails naming the variable and the
    /// file; Permissive runs unsecured; a complete enclave is found.
    #[test]
    fn security_files() {
        let ks = std::env::temp_dir().join(format!("formation_ks_test_{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&ks);
        let sec = |strategy, keystore: Option<&Path>, enclave: &str| SecurityEnv {
            strategy,
            keystore: keystore.map(Path::to_path_buf),
            enclave: enclave.to_string(),
            enclave_from: "test",
        };
        let enforce = SecurityStrategy::Enforce;
        let e = sec(enforce, None, "/a").files().unwrap_err().to_string();
        assert!(e.contains("ROS_SECURITY_KEYSTORE is not set"), "{e}");
        let e = sec(enforce, Some(&ks), "/a")
            .files()
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("ROS_SECURITY_KEYSTORE=") && e.contains("no such directory"),
            "{e}"
        );
        std::fs::create_dir_all(ks.join("enclaves/formation/pilot")).unwrap();
        let e = sec(enforce, Some(&ks), "/formation/agent_1")
            .files()
            .unwrap_err()
            .to_string();
        assert!(e.contains("enclaves/formation/agent_1"), "{e}");
        for f in &ENCLAVE_FILES[..5] {
            std::fs::write(ks.join("enclaves/formation/pilot").join(f), "x").unwrap();
        }
        let e = sec(enforce, Some(&ks), "/formation/pilot")
            .files()
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("permissions.p7s") && e.contains("is missing"),
            "{e}"
        );
        assert_eq!(
            sec(SecurityStrategy::Permissive, Some(&ks), "/formation/pilot")
                .files()
                .unwrap(),
            None
        );
        std::fs::write(ks.join("enclaves/formation/pilot/permissions.p7s"), "x").unwrap();
        let f = sec(enforce, Some(&ks), "/formation/pilot")
            .files()
            .unwrap()
            .unwrap();
        assert_eq!(f.dir, ks.join("enclaves/formation/pilot"));
        let _ = std::fs::remove_dir_all(&ks);
    }
}
