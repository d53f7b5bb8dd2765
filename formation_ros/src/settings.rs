//! A node's settings: one table per binary ([`Spec`]s), each setting both a command-line flag
//! (`--name value`, `--name=value`, `--flag` for booleans; `_` in the name is `-` in the flag)
//! and a ROS 2 parameter of the same name (`-p name:=value`, `--params-file`), declared on the
//! node so `ros2 param list/get` shows it.
//!
//! Precedence, lowest first: the table's default, params files (in order, sections in file
//! order), `-p` (in order), the program's own flags. Settings are fixed at start-up: the
//! parameters are read-only (a remote `ros2 param set` is refused with a message), except the
//! built-in `use_sim_time`.
//!
//! Unknown names are errors when they are given explicitly (own flag, `-p`, or a params-file
//! section naming the node without wildcards); names in wildcard sections (`/**`, `agent_*`)
//! that the node does not have are ignored (such sections are usually shared by several kinds
//! of nodes). A process that hosts several nodes (agent_node with `--agents`) takes one set of
//! settings for all of them: a params file that gives them different values is an error.

use std::collections::BTreeMap;

use ros2_client::ParameterValue;

use crate::error::{Error, Result};
use crate::param_services::ParameterTable;
use crate::params::{ParamValue, ParamsFile};
use crate::ros_args::CommandLine;

/// Type of a setting.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// `bool`; as a flag `--name` alone means true.
    Bool,
    /// `int64`
    Integer,
    /// `double`
    Double,
    /// `string`
    String,
}

/// One setting.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Spec {
    /// Name (parameter name; the flag is `--` + name with `_` replaced by `-`).
    pub name: &'static str,
    /// Type.
    pub kind: Kind,
    /// Default, written as on the command line.
    pub default: &'static str,
    /// One line of help.
    pub help: &'static str,
}

impl Spec {
    /// The command-line flag.
    pub fn flag(&self) -> String {
        format!("--{}", self.name.replace('_', "-"))
    }
}

/// Resolved settings of a process.
#[derive(Debug, Clone)]
pub struct Settings {
    specs: &'static [Spec],
    values: BTreeMap<&'static str, ParamValue>,
    origins: BTreeMap<&'static str, String>,
    use_sim_time: bool,
    ignored: Vec<String>,
}

fn convert(spec: &Spec, v: &ParamValue, what: &str) -> Result<ParamValue> {
    let bad = || {
        Error::config(format!(
            "{what}: `{}` must be a {} (got {} `{}`)",
            spec.name,
            match spec.kind {
                Kind::Bool => "bool",
                Kind::Integer => "integer",
                Kind::Double => "double",
                Kind::String => "string",
            },
            v.type_name(),
            v.display()
        ))
    };
    Ok(match (spec.kind, v) {
        (Kind::Bool, ParamValue::Bool(b)) => ParamValue::Bool(*b),
        (Kind::Bool, ParamValue::String(s)) => match s.as_str() {
            "true" | "True" | "TRUE" => ParamValue::Bool(true),
            "false" | "False" | "FALSE" => ParamValue::Bool(false),
            _ => return Err(bad()),
        },
        (Kind::Integer, ParamValue::Integer(i)) => ParamValue::Integer(*i),
        (Kind::Integer, ParamValue::String(s)) => {
            ParamValue::Integer(s.trim().parse().map_err(|_| bad())?)
        }
        (Kind::Double, ParamValue::Double(d)) => ParamValue::Double(*d),
        (Kind::Double, ParamValue::Integer(i)) => ParamValue::Double(*i as f64),
        (Kind::Double, ParamValue::String(s)) => {
            ParamValue::Double(s.trim().parse().map_err(|_| bad())?)
        }
        (Kind::String, ParamValue::String(s)) => ParamValue::String(s.clone()),
        (Kind::String, other) => ParamValue::String(other.display()),
        _ => return Err(bad()),
    })
}

fn parse_flag_value(spec: &Spec, text: &str, what: &str) -> Result<ParamValue> {
    convert(spec, &ParamValue::String(text.to_string()), what)
        .map_err(|e| Error::usage(e.to_string()))
}

/// Whether the own arguments ask for help (`-h`, `--help`).
pub fn wants_help(cl: &CommandLine) -> bool {
    cl.own.iter().any(|a| a == "-h" || a == "--help")
}

/// The help text of a binary: `about`, then one line per setting.
pub fn help(program: &str, about: &str, specs: &[Spec]) -> String {
    let mut out = format!("{about}\n\nUsage: {program} [OPTIONS] [--ros-args ROS_ARGS...]\n\nOptions (each is also the ROS 2 parameter of the same name, `-p name:=value`):\n");
    for s in specs {
        let arg = match s.kind {
            Kind::Bool => String::new(),
            Kind::Integer => " N".to_string(),
            Kind::Double => " X".to_string(),
            Kind::String => " S".to_string(),
        };
        let default = if s.default.is_empty() {
            String::new()
        } else {
            format!(" [default: {}]", s.default)
        };
        out.push_str(&format!(
            "  {:<28} {}{}\n",
            format!("{}{}", s.flag(), arg),
            s.help.trim(),
            default
        ));
    }
    out.push_str("  -h, --help                   this text\n\nROS arguments: -r __ns:=/NS, -r __node:=NAME, -r FROM:=TO (topics), -p NAME:=VALUE,\n  --params-file FILE (`node: ros__parameters:` YAML), --log-level LEVEL, --disable-rosout-logs.\nEnvironment: ROS_DOMAIN_ID, ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST or ROS_LOCALHOST_ONLY=1\n  (loopback only).\n");
    out
}

impl Settings {
    /// Resolves `specs` from the command line for a process hosting the nodes `node_fqns`
    /// (fully qualified names, used to select params-file sections).
    pub fn resolve(specs: &'static [Spec], cl: &CommandLine, node_fqns: &[String]) -> Result<Self> {
        let find = |name: &str| specs.iter().find(|s| s.name == name);
        let mut values = BTreeMap::new();
        let mut origins = BTreeMap::new();
        for s in specs {
            let v = if s.default.is_empty() && s.kind != Kind::String {
                return Err(Error::config(format!(
                    "setting `{}` has no default",
                    s.name
                )));
            } else {
                parse_flag_value(s, s.default, "default")?
            };
            values.insert(s.name, v);
            origins.insert(s.name, "default".to_string());
        }
        let mut use_sim_time = false;
        let mut ignored = Vec::new();
        // params files
        for path in &cl.ros.params_files {
            let file = ParamsFile::load(path)?;
            let mut per_node: Vec<(String, BTreeMap<String, ParamValue>)> = Vec::new();
            for fqn in node_fqns {
                let mut m = BTreeMap::new();
                for (name, v, exact) in file.for_node(fqn) {
                    if name == "use_sim_time" {
                        match v {
                            ParamValue::Bool(b) => use_sim_time = *b,
                            _ => {
                                return Err(Error::config(format!(
                                    "{path}: `use_sim_time` must be a bool"
                                )))
                            }
                        }
                        continue;
                    }
                    match find(name) {
                        Some(_) => {
                            m.insert(name.to_string(), v.clone());
                        }
                        None if exact => {
                            return Err(Error::config(format!(
                                "{path}: node {fqn} has no parameter `{name}` (known: {})",
                                specs.iter().map(|s| s.name).collect::<Vec<_>>().join(", ")
                            )))
                        }
                        None => ignored.push(format!("{path}: {name}")),
                    }
                }
                per_node.push((fqn.clone(), m));
            }
            for (k, (fqn, m)) in per_node.iter().enumerate() {
                for (name, v) in m {
                    for (ofqn, om) in &per_node[..k] {
                        if let Some(ov) = om.get(name) {
                            if ov != v {
                                return Err(Error::config(format!(
                                    "{path}: `{name}` is {} for {ofqn} but {} for {fqn}: the nodes of one process share their settings",
                                    ov.display(),
                                    v.display()
                                )));
                            }
                        }
                    }
                    let spec = find(name).expect("filtered");
                    values.insert(spec.name, convert(spec, v, path)?);
                    origins.insert(spec.name, format!("params file {path}"));
                }
            }
        }
        // -p
        for (name, v) in &cl.ros.params {
            if name == "use_sim_time" {
                match v {
                    ParamValue::Bool(b) => use_sim_time = *b,
                    _ => return Err(Error::usage("-p use_sim_time: must be true or false")),
                }
                continue;
            }
            let spec = find(name).ok_or_else(|| {
                Error::usage(format!(
                    "--ros-args -p {name}: no such parameter (known: {})",
                    specs.iter().map(|s| s.name).collect::<Vec<_>>().join(", ")
                ))
            })?;
            values.insert(
                spec.name,
                convert(spec, v, "--ros-args -p").map_err(|e| Error::usage(e.to_string()))?,
            );
            origins.insert(spec.name, "-p".to_string());
        }
        // own flags
        let own = &cl.own;
        let mut i = 0;
        while i < own.len() {
            let a = own[i].as_str();
            if a == "-h" || a == "--help" {
                i += 1;
                continue;
            }
            let Some(body) = a.strip_prefix("--") else {
                return Err(Error::usage(format!(
                    "unexpected argument `{a}` (options start with --; see --help)"
                )));
            };
            let (flag, inline) = match body.split_once('=') {
                Some((f, v)) => (f, Some(v.to_string())),
                None => (body, None),
            };
            let name = flag.replace('-', "_");
            let spec = find(&name)
                .ok_or_else(|| Error::usage(format!("unknown option `--{flag}` (see --help)")))?;
            let text = match (inline, spec.kind) {
                (Some(v), _) => v,
                (None, Kind::Bool) => match own.get(i + 1).map(|s| s.as_str()) {
                    Some(v @ ("true" | "false")) => {
                        i += 1;
                        v.to_string()
                    }
                    _ => "true".to_string(),
                },
                (None, _) => {
                    i += 1;
                    own.get(i).cloned().ok_or_else(|| {
                        Error::usage(format!("option `--{flag}` needs a value (see --help)"))
                    })?
                }
            };
            values.insert(
                spec.name,
                parse_flag_value(spec, &text, &format!("--{flag}"))?,
            );
            origins.insert(spec.name, "command line".to_string());
            i += 1;
        }
        Ok(Settings {
            specs,
            values,
            origins,
            use_sim_time,
            ignored,
        })
    }

    fn value(&self, name: &str) -> &ParamValue {
        self.values
            .get(name)
            .unwrap_or_else(|| panic!("setting `{name}` is not in the table"))
    }

    /// A string setting.
    pub fn string(&self, name: &str) -> &str {
        match self.value(name) {
            ParamValue::String(s) => s,
            other => panic!("setting `{name}` is {other:?}, not a string"),
        }
    }

    /// A double setting.
    pub fn double(&self, name: &str) -> f64 {
        match self.value(name) {
            ParamValue::Double(d) => *d,
            other => panic!("setting `{name}` is {other:?}, not a double"),
        }
    }

    /// An integer setting.
    pub fn integer(&self, name: &str) -> i64 {
        match self.value(name) {
            ParamValue::Integer(i) => *i,
            other => panic!("setting `{name}` is {other:?}, not an integer"),
        }
    }

    /// A bool setting.
    pub fn boolean(&self, name: &str) -> bool {
        match self.value(name) {
            ParamValue::Bool(b) => *b,
            other => panic!("setting `{name}` is {other:?}, not a bool"),
        }
    }

    /// Where a setting's value came from (`default`, `params file F`, `-p`, `command line`).
    pub fn origin(&self, name: &str) -> &str {
        self.origins.get(name).map(|s| s.as_str()).unwrap_or("?")
    }

    /// Whether `use_sim_time` was set true.
    pub fn use_sim_time(&self) -> bool {
        self.use_sim_time
    }

    /// Names in wildcard params-file sections that this node does not have.
    pub fn ignored(&self) -> &[String] {
        &self.ignored
    }

    /// One line `name=value` per setting, for the start-up log.
    pub fn summary(&self) -> String {
        self.specs
            .iter()
            .map(|s| format!("{}={}", s.name, self.value(s.name).display()))
            .collect::<Vec<_>>()
            .join(" ")
    }

    /// Every setting (plus `extra`, plus `use_sim_time`) as a read-only parameter, with its help
    /// as description: what the node's parameter services serve
    /// ([`crate::param_services`]).
    pub fn parameters(&self, extra: &[(&str, ParamValue)]) -> ParameterTable {
        let help = |name: &str| {
            self.specs
                .iter()
                .find(|s| s.name == name)
                .map(|s| s.help.trim().to_string())
                .unwrap_or_default()
        };
        let mut all: BTreeMap<String, (ParameterValue, String)> = self
            .values
            .iter()
            .map(|(k, v)| (k.to_string(), (v.to_ros(), help(k))))
            .collect();
        for (k, v) in extra {
            all.insert(
                k.to_string(),
                (v.to_ros(), "set per node by its process".to_string()),
            );
        }
        all.insert(
            "use_sim_time".to_string(),
            (
                ParameterValue::Boolean(self.use_sim_time),
                "ROS 2 convention; the nodes take time from message stamps, not /clock, except agent_node --sensing poses|odometry, whose timer runs on /clock when true"
                    .to_string(),
            ),
        );
        ParameterTable::new(all.into_iter().map(|(k, (v, d))| (k, v, d)))
    }
}

/// A Rust type that a setting can have: its [`Kind`] (what the ROS 2 parameter is) and how a
/// resolved value becomes it. Implemented for `bool`, `i64`, `f64`, `String`, and for enums by
/// [`setting_enum!`].
pub trait SettingType: Sized {
    /// The parameter type.
    const KIND: Kind;
    /// The typed value of setting `name` (already converted to [`Self::KIND`] by
    /// [`Settings::resolve`]); an enum refuses an unknown word, naming the setting and the
    /// choices.
    fn read(settings: &Settings, name: &str) -> Result<Self>;
}

impl SettingType for bool {
    const KIND: Kind = Kind::Bool;
    fn read(settings: &Settings, name: &str) -> Result<Self> {
        Ok(settings.boolean(name))
    }
}

impl SettingType for i64 {
    const KIND: Kind = Kind::Integer;
    fn read(settings: &Settings, name: &str) -> Result<Self> {
        Ok(settings.integer(name))
    }
}

impl SettingType for f64 {
    const KIND: Kind = Kind::Double;
    fn read(settings: &Settings, name: &str) -> Result<Self> {
        Ok(settings.double(name))
    }
}

impl SettingType for String {
    const KIND: Kind = Kind::String;
    fn read(settings: &Settings, name: &str) -> Result<Self> {
        Ok(settings.string(name).to_string())
    }
}

/// Declares an enum whose values are words (a string setting): `setting_enum! { /// doc
/// pub enum Source { /// doc Scenario => "scenario", ... } }` gives the enum, `FromStr`,
/// `Display` (the word) and [`SettingType`].
#[macro_export]
macro_rules! setting_enum {
    ($(#[$meta:meta])* $vis:vis enum $name:ident { $( $(#[doc = $doc:literal])* $variant:ident => $word:literal ),* $(,)? }) => {
        $(#[$meta])*
        #[derive(Debug, Clone, Copy, PartialEq, Eq)]
        $vis enum $name { $( $(#[doc = $doc])* $variant, )* }

        impl $name {
            /// The words this setting takes.
            pub const WORDS: &'static [&'static str] = &[$($word),*];
        }

        impl ::std::str::FromStr for $name {
            type Err = String;
            fn from_str(s: &str) -> ::std::result::Result<Self, String> {
                match s {
                    $($word => Ok($name::$variant),)*
                    other => Err(format!(
                        "`{other}`: expected {}",
                        $name::WORDS.iter().map(|w| format!("`{w}`")).collect::<Vec<_>>().join(", ")
                    )),
                }
            }
        }

        impl ::std::fmt::Display for $name {
            fn fmt(&self, f: &mut ::std::fmt::Formatter<'_>) -> ::std::fmt::Result {
                f.write_str(match self { $($name::$variant => $word,)* })
            }
        }

        impl $crate::settings::SettingType for $name {
            const KIND: $crate::settings::Kind = $crate::settings::Kind::String;
            fn read(settings: &$crate::settings::Settings, name: &str) -> $crate::Result<Self> {
                settings.string(name).parse().map_err(|e: String| {
                    $crate::Error::usage(format!("{name} ({}): {e}", settings.origin(name)))
                })
            }
        }
    };
}

/// Declares a binary's settings as one typed struct and derives the table of [`Spec`]s (flags,
/// ROS 2 parameters, help) from it, so that a setting is named, typed and documented once:
///
/// ```
/// formation_ros::typed_settings! {
///     /// The settings of a binary.
///     pub struct MySettings {
///         /// formation file
///         config: String = "config/paper_case.yaml",
///         /// real-time mode
///         realtime: bool = "false",
///     }
/// }
/// assert_eq!(MySettings::SPECS[1].name, "realtime");
/// ```
///
/// `MySettings::SPECS` is the table for [`Settings::resolve`], and
/// `MySettings::from_settings(&resolved)` the typed values; checks across fields (positive
/// timeouts, ...) belong to the binary's validated type built from it.
#[macro_export]
macro_rules! typed_settings {
    ($(#[$meta:meta])* $vis:vis struct $name:ident { $( $(#[doc = $help:literal])+ $field:ident : $ty:ty = $default:literal ),* $(,)? }) => {
        $(#[$meta])*
        #[derive(Debug, Clone, PartialEq)]
        $vis struct $name { $( $(#[doc = $help])+ pub $field: $ty, )* }

        impl $name {
            /// The settings table (flags, parameters, help).
            pub const SPECS: &'static [$crate::settings::Spec] = &[$(
                $crate::settings::Spec {
                    name: stringify!($field),
                    kind: <$ty as $crate::settings::SettingType>::KIND,
                    default: $default,
                    help: concat!($($help),+),
                },
            )*];

            /// The typed values of resolved settings.
            pub fn from_settings(s: &$crate::settings::Settings) -> $crate::Result<Self> {
                Ok($name { $( $field: <$ty as $crate::settings::SettingType>::read(s, stringify!($field))?, )* })
            }
        }
    };
}

/// A timeout setting: `0` (the default) is "5 sample periods"; an explicit value must be
/// finite and > 0 s. Returns seconds. `what` names the setting in the error.
pub fn timeout_or_periods(settings: &Settings, name: &str, dt: f64) -> Result<f64> {
    let v = settings.double(name);
    if settings.origin(name) == "default" && v == 0.0 {
        return Ok(5.0 * dt);
    }
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        Err(Error::usage(format!(
            "{name} ({}) must be > 0 s, got {v}",
            settings.origin(name)
        )))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const SPECS: &[Spec] = &[
        Spec {
            name: "config",
            kind: Kind::String,
            default: "config/paper_case.yaml",
            help: "formation file",
        },
        Spec {
            name: "duration",
            kind: Kind::Double,
            default: "0",
            help: "s",
        },
        Spec {
            name: "realtime",
            kind: Kind::Bool,
            default: "false",
            help: "real time",
        },
        Spec {
            name: "inject_nan_at",
            kind: Kind::Integer,
            default: "-1",
            help: "step",
        },
    ];

    fn resolve(args: &str, fqns: &[&str]) -> Result<Settings> {
        let cl = CommandLine::parse(args.split_whitespace())?;
        let fqns: Vec<String> = fqns.iter().map(|s| s.to_string()).collect();
        Settings::resolve(SPECS, &cl, &fqns)
    }

    #[test]
    fn defaults_and_flags() {
        let s = resolve("", &["/plant_sim"]).unwrap();
        assert_eq!(s.string("config"), "config/paper_case.yaml");
        assert_eq!(s.double("duration"), 0.0);
        assert!(!s.boolean("realtime"));
        assert_eq!(s.origin("config"), "default");
        let s = resolve(
            "--config c.yaml --duration=60 --realtime --inject-nan-at 7",
            &["/plant_sim"],
        )
        .unwrap();
        assert_eq!(s.string("config"), "c.yaml");
        assert_eq!(s.double("duration"), 60.0);
        assert!(s.boolean("realtime"));
        assert_eq!(s.integer("inject_nan_at"), 7);
        assert_eq!(s.origin("duration"), "command line");
        let s = resolve("--realtime false", &["/p"]).unwrap();
        assert!(!s.boolean("realtime"));
    }

    #[test]
    fn precedence_file_then_p_then_flags() {
        let dir =
            std::env::temp_dir().join(format!("formation_ros_settings_{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let f = dir.join("p.yaml");
        std::fs::write(
            &f,
            "/**:\n  ros__parameters:\n    duration: 5\n    unknown_elsewhere: 1\n    use_sim_time: true\n/plant_sim:\n  ros__parameters:\n    config: file.yaml\n",
        )
        .unwrap();
        let fp = f.to_str().unwrap();
        let s = resolve(&format!("--ros-args --params-file {fp}"), &["/plant_sim"]).unwrap();
        assert_eq!(s.string("config"), "file.yaml");
        assert_eq!(s.double("duration"), 5.0);
        assert!(s.use_sim_time());
        assert_eq!(s.ignored().len(), 1);
        let s = resolve(
            &format!("--ros-args --params-file {fp} -p duration:=7 -- --config cli.yaml"),
            &["/plant_sim"],
        )
        .unwrap();
        assert_eq!(s.double("duration"), 7.0);
        assert_eq!(s.string("config"), "cli.yaml");
        assert_eq!(s.origin("duration"), "-p");
        // an exact section with an unknown name is an error naming the file
        std::fs::write(&f, "/plant_sim:\n  ros__parameters:\n    confg: x\n").unwrap();
        let e = resolve(&format!("--ros-args --params-file {fp}"), &["/plant_sim"])
            .unwrap_err()
            .to_string();
        assert!(e.contains(fp) && e.contains("confg"), "{e}");
        // nodes of one process must agree
        std::fs::write(
            &f,
            "/agent_1:\n  ros__parameters:\n    config: a\n/agent_2:\n  ros__parameters:\n    config: b\n",
        )
        .unwrap();
        let e = resolve(
            &format!("--ros-args --params-file {fp}"),
            &["/agent_1", "/agent_2"],
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("/agent_1") && e.contains("/agent_2"), "{e}");
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn bad_values_and_names() {
        assert_eq!(
            resolve("--duration abc", &["/p"]).unwrap_err().exit_code(),
            2
        );
        assert_eq!(resolve("--bogus 1", &["/p"]).unwrap_err().exit_code(), 2);
        assert_eq!(resolve("--config", &["/p"]).unwrap_err().exit_code(), 2);
        assert_eq!(resolve("stray", &["/p"]).unwrap_err().exit_code(), 2);
        let e = resolve("--ros-args -p nope:=1", &["/p"]).unwrap_err();
        assert!(e.to_string().contains("nope"), "{e}");
        let e = resolve("--ros-args -p realtime:=3", &["/p"]).unwrap_err();
        assert!(e.to_string().contains("realtime"), "{e}");
        let e = resolve("--ros-args --params-file /nonexistent/p.yaml", &["/p"]).unwrap_err();
        assert!(e.to_string().contains("/nonexistent/p.yaml"), "{e}");
    }

    #[test]
    fn help_lists_every_flag() {
        let h = help("plant_sim", "about", SPECS);
        for s in SPECS {
            assert!(h.contains(&s.flag()), "{h}");
        }
    }
}
