//! `summary.json`: the figures of one plant_sim run, written by plant_sim and read back by the
//! tests and the benchmark through the same struct.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

/// The recording's figures (`run.mcap`, or `run_0.mcap`, `run_1.mcap`, ... when split).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RecordingSummary {
    /// File names in the output directory, in order (one unless the recording is split).
    pub files: Vec<String>,
    /// Messages written.
    pub messages: u64,
    /// Size of the files together, bytes.
    pub bytes: u64,
    /// CDR payload bytes.
    pub payload_bytes: u64,
    /// Wall time (s) the node's step loop spent on the recording: serializing and queueing
    /// each message (compression and file I/O run on the recorder's own thread).
    pub write_seconds: f64,
    /// Wall time (s) waited at the end for the writer thread to write what was queued and the
    /// summary section.
    pub finish_seconds: f64,
}

/// `summary.json` (see `formation_ros/README.md`, "Outputs").
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunSummary {
    /// Scenario name.
    pub scenario: String,
    /// Formation file.
    pub config: String,
    /// `lockstep` or `realtime`.
    pub mode: String,
    /// Whether every step ran.
    pub completed: bool,
    /// Why the run stopped early (stall, signal), when it did.
    pub stopped: Option<String>,
    /// Number of agents.
    pub agents: usize,
    /// Degrees of freedom.
    pub dof: usize,
    /// Sample time, s.
    pub dt: f64,
    /// Steps done after step 0.
    pub steps: usize,
    /// Time of the last record, s.
    pub final_time: f64,
    /// max_ij |e_ij| at the last record, m.
    pub final_formation_error: f64,
    /// max over the run of max_ij |e_ij|, m.
    pub peak_formation_error: f64,
    /// Steering point at t_0 (dof components), m.
    pub initial_steering_point: Vec<f64>,
    /// Steering point at the last record, m.
    pub final_steering_point: Vec<f64>,
    /// The steering controller's reference (else the initial steering point), m.
    pub steering_point_reference: Vec<f64>,
    /// |final steering point - reference|, m.
    pub final_steering_point_error: f64,
    /// Wall time from step 0 answered to the end, s.
    pub wall_time_s: f64,
    /// steps / wall_time_s.
    pub steps_per_second: f64,
    /// Counters by reason key.
    pub counters: BTreeMap<String, u64>,
    /// Real time: the loop latency, from the tick publishing step k to each command stamped
    /// t_k received (`formation_ros::latency`); absent in lockstep.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub command_latency: Option<crate::latency::LatencySummary>,
    /// The trajectory file.
    pub csv: String,
    /// The recording, when one was written.
    pub recording: Option<RecordingSummary>,
    /// Every file written in the output directory.
    pub files: Vec<String>,
}

impl RunSummary {
    /// Reads `summary.json`.
    pub fn read(path: &std::path::Path) -> crate::Result<Self> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| crate::Error::runtime(format!("{}: {e}", path.display())))?;
        serde_json::from_str(&text)
            .map_err(|e| crate::Error::runtime(format!("{}: {e}", path.display())))
    }

    /// The count of a reason key (0 when absent).
    pub fn count(&self, key: &str) -> u64 {
        self.counters.get(key).copied().unwrap_or(0)
    }
}
