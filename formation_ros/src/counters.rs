//! Named event counters (dropped inputs, stale inputs, ...), reported at exit and in the
//! plant's summary. Sorted by name, so reports are deterministic.

use std::collections::BTreeMap;

/// Event counters.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Counters(BTreeMap<String, u64>);

impl Counters {
    /// Adds one to `key`.
    pub fn bump(&mut self, key: &str) {
        *self.0.entry(key.to_string()).or_insert(0) += 1;
    }

    /// The count of `key` (0 if never bumped).
    pub fn get(&self, key: &str) -> u64 {
        self.0.get(key).copied().unwrap_or(0)
    }

    /// Sum of the counts whose key starts with `prefix`.
    pub fn total(&self, prefix: &str) -> u64 {
        self.0
            .iter()
            .filter(|(k, _)| k.starts_with(prefix))
            .map(|(_, v)| v)
            .sum()
    }

    /// As a JSON object.
    pub fn to_json(&self) -> serde_json::Value {
        serde_json::Value::Object(
            self.0
                .iter()
                .map(|(k, v)| (k.clone(), serde_json::Value::from(*v)))
                .collect(),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts() {
        let mut c = Counters::default();
        c.bump("dropped_measurement_non_finite");
        c.bump("dropped_measurement_non_finite");
        c.bump("dropped_steering_malformed");
        assert_eq!(c.get("dropped_measurement_non_finite"), 2);
        assert_eq!(c.total("dropped_"), 3);
        assert_eq!(c.get("x"), 0);
        assert_eq!(
            c.to_json().to_string(),
            r#"{"dropped_measurement_non_finite":2,"dropped_steering_malformed":1}"#
        );
    }
}
