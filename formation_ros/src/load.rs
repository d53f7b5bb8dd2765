//! Loading the configuration files with errors that name the file, the field or the agent.

use formation_core::config::Scenario;
use formation_core::{Formation, Gains};

use crate::error::{Error, Result};

fn read(path: &str, what: &str) -> Result<String> {
    std::fs::read_to_string(path)
        .map_err(|e| Error::config(format!("{path}: cannot read the {what} file: {e}")))
}

/// Reads and validates a formation file.
pub fn formation(path: &str) -> Result<Formation> {
    Ok(Formation::from_yaml_str(&read(path, "formation")?, path)?)
}

/// Reads a gains file and checks it against `formation`: dimensions
/// ([`Gains::check_dimensions`]) and graph fingerprint ([`Gains::check_fingerprint`]).
pub fn gains(path: &str, formation: &Formation) -> Result<Gains> {
    let g = Gains::from_yaml_str(&read(path, "gains")?, path)?;
    g.check_dimensions(formation)?;
    g.check_fingerprint(formation)?;
    Ok(g)
}

/// The scenario `name` of `formation` (error lists the known ones).
pub fn scenario(formation: &Formation, name: &str) -> Result<Scenario> {
    Ok(formation.scenario(name)?.clone())
}

/// Parses an agent selection for a formation of `n` agents (numbered from 1): `all`, `3`,
/// `1..4` (inclusive, also `1..=4` and `1-4`), or a comma list of those (`1,3..5`). Sorted,
/// without duplicates. Errors name the agent and the formation size.
pub fn agents(spec: &str, n: usize, source: &str) -> Result<Vec<usize>> {
    let bad = |msg: String| Error::config(format!("agent selection `{spec}`: {msg}"));
    let mut out = std::collections::BTreeSet::new();
    let spec_t = spec.trim();
    if spec_t.is_empty() {
        return Err(bad("empty".into()));
    }
    if spec_t == "all" {
        return Ok((1..=n).collect());
    }
    let num = |s: &str| -> Result<usize> {
        s.trim()
            .parse::<usize>()
            .map_err(|_| bad(format!("`{s}` is not an agent number")))
    };
    for part in spec_t.trim_matches(['[', ']']).split(',') {
        let part = part.trim();
        let (a, b) = if let Some((a, b)) = part.split_once("..=") {
            (num(a)?, num(b)?)
        } else if let Some((a, b)) = part.split_once("..") {
            (num(a)?, num(b)?)
        } else if let Some((a, b)) = part.split_once('-') {
            (num(a)?, num(b)?)
        } else {
            let a = num(part)?;
            (a, a)
        };
        if a > b {
            return Err(bad(format!("empty range {a}..{b}")));
        }
        for i in a..=b {
            if i == 0 || i > n {
                return Err(Error::config(format!(
                    "unknown agent {i}: the formation of {source} has agents 1..={n}"
                )));
            }
            out.insert(i);
        }
    }
    Ok(out.into_iter().collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn agent_selections() {
        assert_eq!(agents("all", 4, "f").unwrap(), [1, 2, 3, 4]);
        assert_eq!(agents("3", 4, "f").unwrap(), [3]);
        assert_eq!(agents("1..4", 4, "f").unwrap(), [1, 2, 3, 4]);
        assert_eq!(agents("4,1..=2, 2", 4, "f").unwrap(), [1, 2, 4]);
        assert_eq!(agents("2-3", 4, "f").unwrap(), [2, 3]);
        assert_eq!(agents("[1, 3]", 4, "f").unwrap(), [1, 3]);
        let e = agents("5", 4, "paper.yaml").unwrap_err().to_string();
        assert!(
            e.contains("agent 5") && e.contains("paper.yaml") && e.contains("1..=4"),
            "{e}"
        );
        assert!(agents("0", 4, "f").is_err());
        assert!(agents("x", 4, "f").is_err());
        assert!(agents("3..1", 4, "f").is_err());
        assert!(agents("", 4, "f").is_err());
    }

    #[test]
    fn missing_files_are_named() {
        let e = formation("/nonexistent/f.yaml").unwrap_err().to_string();
        assert!(e.contains("/nonexistent/f.yaml"), "{e}");
    }
}
