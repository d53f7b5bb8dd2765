//! `plant_sim`: the simulated plant and the owner of simulated time (ARCHITECTURE.md). It
//! integrates the double integrators (1) with the scenario's disturbances
//! (`formation_core::plant::Plant`), plays every sensor of the graph on
//! `/agent_<i>/relative_position/agent_<j>`, and publishes `/agent_<i>/odom`,
//! `/formation/steering_point`, `/formation/markers` and `/clock`.
//!
//! * Lockstep (default): at each t_k it publishes `/clock` t_k and every measurement and the
//!   steering point stamped t_k, then waits until it holds u_i stamped t_k from all N agents
//!   and the pilot's steering command stamped t_k, records the step, and advances. The run is
//!   therefore `formation_core::sim::simulate` over DDS, to the bit.
//! * Real time (`--realtime`): it steps on the wall clock every dt, applying the last command
//!   of each agent (zero-order hold, zero before the first); a command older than
//!   `--command-timeout` is replaced by the brake.
//!
//! The rules of both modes are `formation_ros::machine::plant::PlantMachine`; this binary
//! publishes, records and wakes it.
//!
//! Every step is recorded to `<out>/trajectory.csv` (`formation_core::sim::trajectory_csv`'s
//! format) and the run's figures to `<out>/summary.json`. With `--record` (the default) every
//! message the plant publishes (clock, measurements, steering point, odometry, markers) and
//! every message it receives (each agent's `cmd_accel`, the pilot's steering command) goes to
//! `<out>/run.mcap` (`formation_ros::bag`: ros2 profile, CDR bytes as published, log and
//! publish times in simulated ns; received messages are logged at the step they arrived in),
//! or with `--record-split S` to `<out>/run_0.mcap`, `run_1.mcap`, ..., one per S seconds of
//! simulated time.
//! At the end, `trajectories.svg`, `formation_errors.svg` and `positions.svg`
//! (`formation_ros::plot`) are drawn from the recorded steps. On Ctrl-C or a stalled step the
//! files are still completed (CSV flushed, MCAP summary written, figures drawn).

use std::cell::RefCell;
use std::collections::BTreeMap;
use std::io::Write;
use std::time::{Duration, Instant};

use formation_core::config::{self, Scenario};
use formation_core::plant::Plant;
use formation_core::sim::{SimResult, SimSummary, StepRecord};
use formation_core::vstruct::{Quat, VirtualStructure};
use formation_core::Formation;
use formation_msgs::{
    AccelStamped, Clock, ColorRGBA, DiagnosticArray, Header, Marker, MarkerArray, Odometry, Point,
    RosMessage, SteeringCommand, TFMessage, Time, Vector3, Vector3Stamped,
};
use formation_ros::bag::{Channel, Recorder, RecorderThread};
use formation_ros::context::{create_context, DdsEnv};
use formation_ros::convert::{self, StepClock};
use formation_ros::counters::Counters;
use formation_ros::diagnostics;
use formation_ros::logging::Logger;
use formation_ros::machine::plant::{PlantInput, PlantMachine, PlantRules, PlantStep};
use formation_ros::machine::Action;
use formation_ros::matched::Subscribers;
use formation_ros::node::{self, RosNode};
use formation_ros::reason::Reason;
use formation_ros::ros_args::CommandLine;
use formation_ros::settings::{self, timeout_or_periods, Settings};
use formation_ros::summary::{RecordingSummary, RunSummary};
use formation_ros::{load, plot, qos, record, topics, Error, Result};
use nalgebra::Vector3 as V3;
use ros2_client::Publisher;
use tokio::sync::mpsc;

const PROGRAM: &str = "plant_sim";
const ABOUT: &str = "plant_sim: simulated double integrators, sensors and time of the formation.";

formation_ros::typed_settings! {
    /// plant_sim's settings (each a flag and a read-only ROS 2 parameter).
    struct PlantSettings {
        /// formation file
        config: String = "config/paper_case.yaml",
        /// scenario of the formation file (initial state, disturbances, noise, duration)
        scenario: String = "sim2",
        /// length of the run, s (0: the scenario's)
        duration: f64 = "0",
        /// directory for trajectory.csv, summary.json, run.mcap and the SVG figures (empty: write nothing)
        out: String = "",
        /// record every published and received message to <out>/run.mcap
        record: bool = "true",
        /// split the recording: a new file every this many s of simulated time, <out>/run_0.mcap, run_1.mcap, ... (rosbag2's --max-bag-duration; bounds the recorder's memory in long runs); 0: one file
        record_split: f64 = "0",
        /// real-time mode: step on the wall clock, hold the last commands (default: lockstep)
        realtime: bool = "false",
        /// real time: a command older than this (s) is replaced by the brake; 0 = 5 sample periods
        command_timeout: f64 = "0",
        /// the brake's bound, m/s^2 (acceleration opposing the velocity, zero at rest)
        brake_accel: f64 = "2",
        /// apply each command this many steps late (both modes)
        command_delay_steps: i64 = "0",
        /// first-order actuator lag tau, s: each agent's applied acceleration follows its command, a' = (u - a)/tau (0: the ideal double integrator)
        actuator_lag: f64 = "0",
        /// lockstep: give up when a step's inputs are not all in after this long, s
        step_timeout: f64 = "10",
        /// lockstep: the same for the first step (discovery of every node); real time: the warm-up, s
        startup_timeout: f64 = "60",
        /// publish /formation/markers every this many steps (0: never)
        markers_every: i64 = "10",
        /// publish /agent_<i>/odom every this many steps (0: never; -1: scale with N, every ceil(N/4) steps, at most 4 odometry messages per step in all: every step up to 4 agents, every 25th at N = 100; agent i at the steps k = i-1 mod odom_every)
        odom_every: i64 = "-1",
        /// publish /diagnostics once per second of wall time
        diagnostics: bool = "true",
        /// run the node's threads under SCHED_FIFO at this priority (1-99; 0 = the default scheduler), for real time on a loaded machine; needs CAP_SYS_NICE or an rtprio limit
        rt_priority: i64 = "0",
        /// publish /clock (only one plant_sim of a ROS domain may: false for the others)
        publish_clock: bool = "true",
        /// broadcast /tf (world -> <ns>/agent_<i>, world -> <ns>/formation) at this rate, Hz of simulated time (0: never)
        tf_rate: f64 = "20",
        /// test: at this step publish a NaN measurement and steering point before the valid ones
        inject_nan_at: i64 = "-1",
        /// test (real time): the sensor `I,J` (agent I measures J) publishes nothing during --silence-for s from --silence-at s of simulated time
        silence_sensor: String = "",
        /// test: start of the sensor's silence, s
        silence_at: f64 = "0",
        /// test: length of the sensor's silence, s
        silence_for: f64 = "0",
        /// offer the rcl_interfaces parameter services (ros2 param ...)
        parameter_services: bool = "true",
    }
}

const LIMIT: Duration = Duration::from_secs(1);

/// Agent-records kept for the figures (thinned beyond it): 5 000 steps of the paper's 4 agents
/// (50 s at 100 Hz; a longer run keeps every 2nd, 4th, ... step), 1 000 of 20 agents, 200 of
/// 100; a few MB of memory at most, reached in the first seconds of a run.
const FIGURE_RECORDS: usize = 20_000;

/// `odom_every = -1`: odometry of all agents together at most this many messages per step.
const ODOM_PER_STEP: usize = 4;

/// Whether agent `i` (from 0) publishes its odometry at step `k` with `--odom-every every`
/// (> 0): every `every` steps, staggered by agent (agent i at the steps k = i mod every), so
/// that N agents send at most ceil(N / every) messages a step instead of all N in one step.
/// In real time at N = 100 (every 25th step) the burst of 100 on one step in 25 delayed that
/// step's commands by about 1.7 ms (plant_sim's per-command loop latency, measured).
fn odometry_due(k: u64, i: usize, every: u64) -> bool {
    k % every == i as u64 % every
}

struct Outputs {
    csv: Option<std::io::BufWriter<std::fs::File>>,
    dir: Option<std::path::PathBuf>,
    /// The steps for the figures (kept only when there is an output directory), thinned so
    /// that a long run's memory stays bounded ([`record::Thinned`]).
    history: record::Thinned<StepRecord>,
}

/// The MCAP channels of the plant's topics (the order of the publishers).
struct Channels {
    clock: Channel<Clock>,
    measurements: Vec<Channel<Vector3Stamped>>,
    steering_point: Channel<Odometry>,
    odom: Vec<Channel<Odometry>>,
    markers: Channel<MarkerArray>,
    tf: Channel<TFMessage>,
    cmd: Vec<Channel<AccelStamped>>,
    steering: Channel<SteeringCommand>,
}

/// The recording: the file, its channels and the time spent writing it.
struct Bag {
    rec: RecorderThread,
    ch: Channels,
    seconds: f64,
}

/// A published message waiting to be written to the recording.
type Queued = Box<dyn FnOnce(&mut Bag) -> Result<()>>;

fn nanos(t: &Time) -> u64 {
    u64::try_from(t.to_nanos()).unwrap_or(0)
}

struct Io {
    clock: StepClock,
    bag: RefCell<Option<Bag>>,
    edges: Vec<(usize, usize)>,
    measurements: Vec<Publisher<Vector3Stamped>>,
    steering_point: Publisher<Odometry>,
    odom: Vec<Publisher<Odometry>>,
    markers: Publisher<MarkerArray>,
    clock_pub: Option<Publisher<Clock>>,
    tf_pub: Publisher<TFMessage>,
    odom_every: u64,
    markers_every: u64,
    /// Broadcast /tf every this many steps (0: never).
    tf_every: u64,
    /// Frames in the node's namespace: agent i (`<ns>/agent_<i>`), the virtual structure
    /// (`<ns>/formation`), the steering point's odometry (`<ns>/steering_point`); marker
    /// namespaces carry the prefix too, so two formations show apart in one RViz.
    agent_frames: Vec<String>,
    formation_frame: String,
    steering_frame: String,
    marker_prefix: String,
    inject: Option<u64>,
    /// Test: this edge (index into `edges`) publishes nothing in these steps.
    silence: Option<(usize, std::ops::Range<u64>)>,
    /// Which writers have matched readers (viewer topics are not written to DDS without one).
    subscribers: Subscribers,
    /// Publish the steering point before the sensors (lockstep), or after them (real time).
    steering_first: bool,
    log: std::sync::Arc<Logger>,
}

impl Io {
    /// Publishes `msg` (stamped `stamp`) and, when recording, queues it for the channel `pick`
    /// chooses: the queue is written by [`Io::record_queued`] once every input of the step is
    /// out, so that the recording is not on the step's critical path. A `viewer` message
    /// (odometry, markers, `/clock`) is recorded but not written to DDS while no reader is
    /// matched (`formation_ros::matched`).
    #[allow(clippy::too_many_arguments)]
    fn emit<T: RosMessage + Clone + std::fmt::Debug + 'static>(
        &self,
        what: &str,
        publisher: &Publisher<T>,
        pick: impl Fn(&Channels) -> &Channel<T> + 'static,
        stamp: Time,
        msg: T,
        c: &mut Counters,
        queue: &mut Vec<Queued>,
        viewer: bool,
    ) {
        if self.bag.borrow().is_some() {
            let m = msg.clone();
            queue.push(Box::new(move |bag: &mut Bag| {
                let ns = nanos(&stamp);
                bag.rec.write(pick(&bag.ch), ns, ns, &m)
            }));
        }
        if viewer && !self.subscribers.any(&publisher.guid()) {
            c.bump(Reason::ViewerWriteSkipped);
            return;
        }
        self.warn_publish(what, publisher.publish(msg), c);
    }

    /// Writes the queued messages of [`Io::emit`] to the recording, in publication order.
    fn record_queued(&self, queue: Vec<Queued>) -> Result<()> {
        if let Some(bag) = self.bag.borrow_mut().as_mut() {
            let t = Instant::now();
            for q in queue {
                q(bag)?;
            }
            bag.seconds += t.elapsed().as_secs_f64();
        }
        Ok(())
    }

    /// Records a received message at step k (publish time: its stamp when on or after t_0).
    fn record_input<T: RosMessage>(
        &self,
        k: u64,
        pick: impl Fn(&Channels) -> &Channel<T>,
        stamp: &Time,
        msg: &T,
    ) -> Result<()> {
        if let Some(bag) = self.bag.borrow_mut().as_mut() {
            let t = Instant::now();
            let log = nanos(&self.clock.stamp(k));
            let publish = if stamp.to_nanos() >= 0 {
                nanos(stamp)
            } else {
                log
            };
            bag.rec.write(pick(&bag.ch), log, publish, msg)?;
            bag.seconds += t.elapsed().as_secs_f64();
        }
        Ok(())
    }

    fn warn_publish<E: std::fmt::Debug>(
        &self,
        what: &str,
        r: std::result::Result<(), E>,
        c: &mut Counters,
    ) {
        if let Err(e) = r {
            c.bump(Reason::PublishFailed);
            self.log.warn_limited("publish", LIMIT, || {
                format!("publishing {what} failed: {e:?}")
            });
        }
    }

    /// Publishes the inputs of step k, then records them. Lockstep: the steering point first,
    /// because plant -> pilot -> agents -> plant is the longest path of a step (this order
    /// took the paper's case from about 2200 to 3300 steps/s). Real time: the sensors first,
    /// so that the pilot's answer to step k reaches the agents after they computed step k and
    /// every agent holds the same steering command (that of step k-1); published first, it
    /// raced the measurements and agents of one step held different commands. Then `/clock`
    /// and the odometry, which nothing in the loop waits for.
    fn publish_inputs(&self, k: u64, plant: &Plant, c: &mut Counters) -> Result<()> {
        let stamp = self.clock.stamp(k);
        let mut queue: Vec<Queued> = Vec::new();
        let (ps, vs) = plant.steering_point();
        if self.inject == Some(k) {
            if let Some(p) = self.measurements.first() {
                let nan = V3::new(f64::NAN, 0.0, 0.0);
                self.emit(
                    "a NaN measurement",
                    p,
                    |ch| &ch.measurements[0],
                    stamp,
                    convert::measurement_msg(stamp, &nan),
                    c,
                    &mut queue,
                    false,
                );
            }
            let bad = convert::odometry(
                stamp,
                &self.steering_frame,
                &V3::new(f64::NAN, 0.0, 0.0),
                &vs,
            );
            self.emit(
                "a NaN steering point",
                &self.steering_point,
                |ch| &ch.steering_point,
                stamp,
                bad,
                c,
                &mut queue,
                false,
            );
            c.bump(Reason::InjectedNan);
            let (i, j) = self.edges[0];
            self.log.warn(&format!(
                "test: injected a NaN measurement on {} and a NaN steering point at step {k}",
                topics::relative_position(i + 1, j + 1)
            ));
        }
        let emit_steering_point = |c: &mut Counters, queue: &mut Vec<Queued>| {
            self.emit(
                "the steering point",
                &self.steering_point,
                |ch| &ch.steering_point,
                stamp,
                convert::odometry(stamp, &self.steering_frame, &ps, &vs),
                c,
                queue,
                false,
            )
        };
        if self.steering_first {
            emit_steering_point(c, &mut queue);
        }
        let mut by_agent: BTreeMap<usize, Vec<(usize, V3<f64>)>> = BTreeMap::new();
        for (ei, (e, pubr)) in self.edges.iter().zip(&self.measurements).enumerate() {
            if self
                .silence
                .as_ref()
                .is_some_and(|(se, steps)| *se == ei && steps.contains(&k))
            {
                continue;
            }
            let m = by_agent
                .entry(e.0)
                .or_insert_with(|| plant.measurements(e.0));
            let d = m
                .iter()
                .find(|(j, _)| *j == e.1)
                .map(|(_, d)| *d)
                .unwrap_or_default();
            self.emit(
                "a measurement",
                pubr,
                move |ch| &ch.measurements[ei],
                stamp,
                convert::measurement_msg(stamp, &d),
                c,
                &mut queue,
                false,
            );
        }
        if !self.steering_first {
            emit_steering_point(c, &mut queue);
        }
        if let Some(clock_pub) = &self.clock_pub {
            self.emit(
                "/clock",
                clock_pub,
                |ch| &ch.clock,
                stamp,
                Clock { clock: stamp },
                c,
                &mut queue,
                true,
            );
        }
        if self.odom_every > 0 {
            for (i, p) in self.odom.iter().enumerate() {
                if !odometry_due(k, i, self.odom_every) {
                    continue;
                }
                let o = convert::odometry(
                    stamp,
                    &self.agent_frames[i],
                    &plant.positions()[i],
                    &plant.velocities()[i],
                );
                self.emit(
                    "odometry",
                    p,
                    move |ch| &ch.odom[i],
                    stamp,
                    o,
                    c,
                    &mut queue,
                    true,
                );
            }
        }
        self.record_queued(queue)
    }

    fn publish_markers(
        &self,
        k: u64,
        formation: &Formation,
        rec: &StepRecord,
        c: &mut Counters,
    ) -> Result<()> {
        if self.markers_every == 0 || !k.is_multiple_of(self.markers_every) {
            return Ok(());
        }
        let header = Header::world(self.clock.stamp(k));
        let pt = |v: &V3<f64>| Point::new(v.x, v.y, v.z);
        let marker =
            |ns: &str, id: i32, kind: i32, scale: f64, color: ColorRGBA, points: Vec<Point>| {
                Marker {
                    header: header.clone(),
                    ns: format!("{}{ns}", self.marker_prefix),
                    id,
                    r#type: kind,
                    action: Marker::ADD,
                    scale: Vector3::new(scale, scale, scale),
                    color,
                    points,
                    ..Marker::default()
                }
            };
        let vs = VirtualStructure {
            q: rec.steering.q,
            omega: rec.steering.omega,
        };
        let desired: Vec<Point> = formation
            .shape
            .iter()
            .map(|d| pt(&(rec.steering_point + vs.reference(d, &rec.steering.tau).position)))
            .collect();
        let edges: Vec<Point> = formation
            .graph
            .edges()
            .iter()
            .flat_map(|&(i, j)| [pt(&rec.p[i]), pt(&rec.p[j])])
            .collect();
        let array = MarkerArray {
            markers: vec![
                marker(
                    "agents",
                    0,
                    Marker::SPHERE_LIST,
                    0.3,
                    ColorRGBA::new(0.1, 0.4, 1.0, 1.0),
                    rec.p.iter().map(pt).collect(),
                ),
                marker(
                    "sensing_edges",
                    1,
                    Marker::LINE_LIST,
                    0.03,
                    ColorRGBA::new(0.6, 0.6, 0.6, 1.0),
                    edges,
                ),
                marker(
                    "steering_point",
                    2,
                    Marker::SPHERE_LIST,
                    0.2,
                    ColorRGBA::new(1.0, 0.2, 0.1, 1.0),
                    vec![pt(&rec.steering_point)],
                ),
                marker(
                    "desired_shape",
                    3,
                    Marker::SPHERE_LIST,
                    0.3,
                    ColorRGBA::new(0.1, 0.9, 0.2, 0.4),
                    desired,
                ),
            ],
        };
        let mut queue: Vec<Queued> = Vec::new();
        self.emit(
            "markers",
            &self.markers,
            |ch| &ch.markers,
            self.clock.stamp(k),
            array,
            c,
            &mut queue,
            true,
        );
        self.record_queued(queue)
    }
}

impl Io {
    /// Broadcasts step k's transforms on `/tf` (every `tf_every` steps): `world ->
    /// <ns>/agent_<i>` at p_i (identity rotation: the agents are points) and `world ->
    /// <ns>/formation` at the steering point p^s with the virtual structure's attitude q^F.
    fn publish_tf(&self, k: u64, rec: &StepRecord, c: &mut Counters) -> Result<()> {
        if self.tf_every == 0 || !k.is_multiple_of(self.tf_every) {
            return Ok(());
        }
        let stamp = self.clock.stamp(k);
        let mut transforms: Vec<_> = rec
            .p
            .iter()
            .zip(&self.agent_frames)
            .map(|(p, frame)| convert::transform(stamp, frame, p, &Quat::IDENTITY))
            .collect();
        transforms.push(convert::transform(
            stamp,
            &self.formation_frame,
            &rec.steering_point,
            &rec.steering.q,
        ));
        let mut queue: Vec<Queued> = Vec::new();
        self.emit(
            "/tf",
            &self.tf_pub,
            |ch| &ch.tf,
            stamp,
            TFMessage { transforms },
            c,
            &mut queue,
            true,
        );
        self.record_queued(queue)
    }
}

fn write_summary(out: &Outputs, value: &RunSummary, log: &Logger) -> Result<()> {
    if let Some(dir) = &out.dir {
        let path = dir.join("summary.json");
        let text = serde_json::to_string_pretty(value).unwrap_or_default();
        std::fs::write(&path, text + "\n")
            .map_err(|e| Error::runtime(format!("{}: cannot write: {e}", path.display())))?;
        log.info(&format!("wrote {}", path.display()));
    }
    Ok(())
}

fn csv_write(out: &mut Outputs, text: &str) -> Result<()> {
    if let Some(w) = out.csv.as_mut() {
        w.write_all(text.as_bytes())
            .map_err(|e| Error::runtime(format!("writing trajectory.csv: {e}")))?;
    }
    Ok(())
}

fn vec_dof(v: &V3<f64>, dof: usize) -> Vec<f64> {
    v.iter().take(dof).copied().collect()
}

/// The reference of the steering point: the steering controller's, else where it started.
fn steering_reference(scenario: &Scenario, initial: &V3<f64>) -> V3<f64> {
    match &scenario.pilot {
        config::Pilot::Steering { reference, .. } => *reference,
        _ => *initial,
    }
}

/// An input from DDS.
enum Ev {
    Command(usize, std::result::Result<AccelStamped, String>),
    Steering(std::result::Result<SteeringCommand, String>),
}

/// plant_sim's validated settings.
struct PlantConfig {
    steps: u64,
    duration: f64,
    odom_every: u64,
    markers_every: u64,
    tf_every: u64,
    /// New recording file every this many ns of log time.
    record_split: Option<std::num::NonZeroU64>,
    rules: PlantRules,
    silence: Option<(usize, usize, f64, f64)>,
}

fn validate(
    s: &PlantSettings,
    resolved: &Settings,
    scenario: &Scenario,
    dt: f64,
    n: usize,
) -> Result<PlantConfig> {
    let duration = match s.duration {
        0.0 => scenario.duration,
        d if d.is_finite() && d > 0.0 => d,
        d => {
            return Err(Error::config(format!(
                "duration must be > 0 s (or 0: the scenario's), got {d}"
            )))
        }
    };
    let steps = ((duration / dt).round() as u64).max(1);
    let every = |name: &str, v: i64| -> Result<u64> {
        u64::try_from(v).map_err(|_| Error::config(format!("{name} must be >= 0, got {v}")))
    };
    let positive = |name: &str, v: f64| -> Result<f64> {
        if v.is_finite() && v > 0.0 {
            Ok(v)
        } else {
            Err(Error::config(format!("{name} must be > 0 s, got {v}")))
        }
    };
    if !(s.brake_accel.is_finite() && s.brake_accel >= 0.0) {
        return Err(Error::config(format!(
            "brake_accel must be >= 0 m/s^2, got {}",
            s.brake_accel
        )));
    }
    let silence = if s.silence_sensor.is_empty() {
        None
    } else {
        let bad = || {
            Error::usage(format!(
                "silence_sensor `{}`: expected `I,J`, an edge of the graph (agent I measures J, from 1)",
                s.silence_sensor
            ))
        };
        let (i, j) = s.silence_sensor.split_once(',').ok_or_else(bad)?;
        let (i, j): (usize, usize) = (
            i.trim().parse().map_err(|_| bad())?,
            j.trim().parse().map_err(|_| bad())?,
        );
        if i == 0 || j == 0 || i > n || j > n {
            return Err(bad());
        }
        if !s.realtime {
            return Err(Error::usage(
                "silence_sensor needs --realtime (a silent sensor stalls the lockstep)",
            ));
        }
        Some((
            i - 1,
            j - 1,
            s.silence_at,
            positive("silence_for", s.silence_for)?,
        ))
    };
    let tf_every = match s.tf_rate {
        0.0 => 0,
        r if r.is_finite() && r > 0.0 && r <= 1.0 / dt + 1e-9 => {
            ((1.0 / (r * dt)).round() as u64).max(1)
        }
        r => {
            return Err(Error::config(format!(
                "tf_rate must be 0 (no /tf) or in (0, {}] Hz (the sample rate), got {r}",
                1.0 / dt
            )))
        }
    };
    let record_split = match s.record_split {
        0.0 => None,
        v if v.is_finite() && v >= dt && v <= 1e9 => {
            std::num::NonZeroU64::new((v * 1e9).round() as u64)
        }
        v => {
            return Err(Error::config(format!(
                "record_split must be 0 (one file) or in [{dt}, 1e9] s (at least a sample period), got {v}"
            )))
        }
    };
    Ok(PlantConfig {
        steps,
        tf_every,
        record_split,
        duration,
        odom_every: match s.odom_every {
            -1 => n.div_ceil(ODOM_PER_STEP) as u64,
            v => every("odom_every", v).map_err(|_| {
                Error::config(format!(
                    "odom_every must be >= 0 (or -1: scale with the number of agents), got {v}"
                ))
            })?,
        },
        markers_every: every("markers_every", s.markers_every)?,
        rules: PlantRules {
            realtime: s.realtime,
            step_timeout: positive("step_timeout", s.step_timeout)?,
            startup_timeout: positive("startup_timeout", s.startup_timeout)?,
            command_timeout: timeout_or_periods(resolved, "command_timeout", dt)?,
            brake_accel: s.brake_accel,
            command_delay_steps: usize::try_from(s.command_delay_steps).map_err(|_| {
                Error::config(format!(
                    "command_delay_steps must be >= 0, got {}",
                    s.command_delay_steps
                ))
            })?,
            steps,
        },
        silence,
    })
}

async fn run() -> Result<()> {
    let cl = CommandLine::from_env()?;
    if settings::wants_help(&cl) {
        println!("{}", settings::help(PROGRAM, ABOUT, PlantSettings::SPECS));
        return Ok(());
    }
    let (ns, name) = node::identity(&cl.ros, "plant_sim");
    let resolved = Settings::resolve(PlantSettings::SPECS, &cl, &[node::fqn(&ns, &name)])?;
    let s = PlantSettings::from_settings(&resolved)?;
    // before the DDS participant and every other thread: they inherit the policy
    formation_ros::sched::apply_setting(&resolved)?;
    let formation = load::formation(&s.config)?;
    let scenario = load::scenario(&formation, &s.scenario)?;
    let dt = formation.sample_time;
    let clock = StepClock::new(dt);
    let n = formation.agents();
    let dof = formation.dof;
    let cfg = validate(&s, &resolved, &scenario, dt, n)?;
    let steps = cfg.steps;
    let realtime = s.realtime;
    let mut plant = Plant::new(&formation, &scenario, dt)?;
    plant.set_actuator_lag(s.actuator_lag).map_err(|e| {
        Error::config(format!(
            "actuator_lag: {e} (the first-order lag of every agent's acceleration, s)"
        ))
    })?;
    let edges = formation.graph.edges().to_vec();
    let silence = match cfg.silence {
        Some((i, j, at, length)) => {
            let e = edges.iter().position(|&x| x == (i, j)).ok_or_else(|| {
                Error::usage(format!(
                    "silence_sensor {},{}: agent {} does not measure agent {} in {}",
                    i + 1,
                    j + 1,
                    i + 1,
                    j + 1,
                    formation.source
                ))
            })?;
            let from = (at / dt).round().max(0.0) as u64;
            Some((e, from..from + (length / dt).round() as u64))
        }
        None => None,
    };

    let mut out = Outputs {
        csv: None,
        dir: None,
        history: record::Thinned::new(FIGURE_RECORDS / n.max(1)),
    };
    if !s.out.is_empty() {
        let dir = std::path::PathBuf::from(&s.out);
        std::fs::create_dir_all(&dir).map_err(|e| {
            Error::config(format!(
                "{}: cannot create the output directory: {e}",
                dir.display()
            ))
        })?;
        let path = dir.join("trajectory.csv");
        let f = std::fs::File::create(&path)
            .map_err(|e| Error::config(format!("{}: cannot create: {e}", path.display())))?;
        out.csv = Some(std::io::BufWriter::new(f));
        out.dir = Some(dir);
    }
    // the recording's file is created before DDS starts, so a bad path fails at once
    let recorder = match &out.dir {
        Some(dir) if s.record => Some(Recorder::create_split(
            dir.join("run.mcap"),
            cfg.record_split,
        )?),
        _ => None,
    };

    let env = DdsEnv::from_env()?;
    let ctx = create_context(&env)?;
    // before any writer exists, so that no match is missed
    let subscribers = Subscribers::track(&ctx);
    let mut rn = RosNode::new(&ctx, &ns, &name, &cl.ros, &resolved, &[])?;
    let log = rn.log.clone();
    log.info(&env.describe());
    let mut measurements = Vec::new();
    for &(i, j) in &edges {
        measurements.push(rn.publisher::<Vector3Stamped>(
            &topics::relative_position(i + 1, j + 1),
            qos::data(realtime, true),
        )?);
    }
    let steering_point =
        rn.publisher::<Odometry>(topics::STEERING_POINT, qos::data(realtime, true))?;
    let mut odom = Vec::new();
    for i in 1..=n {
        odom.push(rn.publisher::<Odometry>(&topics::odom(i), qos::VIEWER)?);
    }
    let markers = rn.publisher::<MarkerArray>(topics::MARKERS, qos::VIEWER)?;
    let clock_pub = if s.publish_clock {
        Some(rn.publisher::<Clock>(topics::CLOCK, qos::CLOCK)?)
    } else {
        None
    };
    let tf_pub = rn.publisher::<TFMessage>(topics::TF, qos::TF)?;
    let diagnostics_pub = if s.diagnostics {
        Some(rn.publisher::<DiagnosticArray>(topics::DIAGNOSTICS, qos::DIAGNOSTICS)?)
    } else {
        None
    };
    let bag = match recorder {
        Some(mut rec) => {
            let sensor = qos::data(realtime, true);
            let command = qos::data(realtime, false);
            // channels under the resolved names (what `ros2 bag` would record)
            let r = |t: &str| rn.resolve(t);
            let mut ch = Channels {
                clock: rec.channel(&r(topics::CLOCK), &qos::CLOCK)?,
                measurements: Vec::new(),
                steering_point: rec.channel(&r(topics::STEERING_POINT), &sensor)?,
                odom: Vec::new(),
                markers: rec.channel(&r(topics::MARKERS), &qos::VIEWER)?,
                tf: rec.channel(&r(topics::TF), &qos::TF)?,
                cmd: Vec::new(),
                steering: rec.channel(&r(topics::STEERING), &command)?,
            };
            for &(i, j) in &edges {
                ch.measurements
                    .push(rec.channel(&r(&topics::relative_position(i + 1, j + 1)), &sensor)?);
            }
            for i in 1..=n {
                ch.odom
                    .push(rec.channel(&r(&topics::odom(i)), &qos::VIEWER)?);
            }
            for i in 1..=n {
                ch.cmd
                    .push(rec.channel(&r(&topics::cmd_accel(i)), &command)?);
            }
            // compression and file I/O on the recorder's own thread from here on
            Some(Bag {
                rec: rec.spawn()?,
                ch,
                seconds: 0.0,
            })
        }
        None => None,
    };
    let (tx, mut rx) = mpsc::unbounded_channel();
    for i in 0..n {
        let sub = rn.subscription::<AccelStamped>(
            &topics::cmd_accel(i + 1),
            qos::reader(realtime, false),
        )?;
        node::forward(sub, tx.clone(), move |r| Ev::Command(i, r));
    }
    let sub = rn.subscription::<SteeringCommand>(topics::STEERING, qos::reader(realtime, false))?;
    node::forward(sub, tx, Ev::Steering);
    if s.parameter_services {
        rn.spawn_parameter_services()?;
    }
    log.info(&format!(
        "scenario `{}` of {}: {n} agents, dof {dof}, dt {dt} s, {steps} steps ({} s), {} mode, command_timeout {} s, command delay {} steps, actuator lag {} s; {}",
        scenario.name,
        formation.source,
        cfg.duration,
        if realtime { "real-time" } else { "lockstep" },
        cfg.rules.command_timeout,
        cfg.rules.command_delay_steps,
        plant.actuator_lag(),
        resolved.summary()
    ));
    if let Some((e, steps)) = &silence {
        let (i, j) = edges[*e];
        log.warn(&format!(
            "test: sensor {}<-{} silent during steps {steps:?}",
            i + 1,
            j + 1
        ));
    }
    let io = Io {
        clock,
        bag: RefCell::new(bag),
        edges: edges.clone(),
        measurements,
        steering_point,
        odom,
        markers,
        clock_pub,
        tf_pub,
        odom_every: cfg.odom_every,
        markers_every: cfg.markers_every,
        tf_every: cfg.tf_every,
        agent_frames: (1..=n)
            .map(|i| rn.frame(&topics::agent_node_name(i)))
            .collect(),
        formation_frame: rn.frame("formation"),
        steering_frame: rn.frame("steering_point"),
        marker_prefix: match rn.namespace().trim_matches('/') {
            "" => String::new(),
            ns => format!("{ns}/"),
        },
        inject: u64::try_from(s.inject_nan_at).ok(),
        silence,
        steering_first: !realtime,
        subscribers,
        log: log.clone(),
    };

    let mut machine = PlantMachine::new(plant, clock, cfg.rules.clone());
    // the binary's own events (viewer writes skipped, failed publishes, test hooks)
    let mut io_counters = Counters::default();
    let mut first: Option<StepRecord> = None;
    let mut last: Option<StepRecord> = None;
    let mut peak = 0.0f64;
    let mut started = Instant::now();
    let mut done_steps = 0u64;
    let t0 = Instant::now();
    let t0_tokio = tokio::time::Instant::now();
    let now = || t0.elapsed().as_secs_f64();
    let shutdown = formation_ros::shutdown_signal();
    tokio::pin!(shutdown);
    let hardware_id = diagnostics::hardware_id();
    let mut reported = Counters::default();
    let mut diag_tick = tokio::time::interval(Duration::from_secs_f64(diagnostics::PERIOD_S));
    diag_tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    let mut aborted: Option<String> = None;
    let mut actions = machine.start(now());
    'run: loop {
        let mut list = std::mem::take(&mut actions);
        let mut published = false;
        while !list.is_empty() {
            for a in std::mem::take(&mut list) {
                match a {
                    Action::Log { level, limit, text } => log.machine(level, limit, text),
                    Action::Publish(PlantStep::Publish(k)) => {
                        io.publish_inputs(k, machine.plant(), &mut io_counters)?;
                        published = true;
                    }
                    Action::Publish(PlantStep::Finished {
                        k,
                        state,
                        u,
                        steering,
                    }) => {
                        if k == 0 {
                            started = Instant::now();
                        }
                        let rec = StepRecord {
                            t: state.t,
                            formation_errors: record::formation_errors(
                                &formation, &state.p, &steering,
                            ),
                            p: state.p,
                            v: state.v,
                            u,
                            steering_point: state.steering_point,
                            steering_velocity: state.steering_velocity,
                            steering,
                        };
                        csv_write(&mut out, &record::csv_rows(dof, dt, &rec, k == 0))?;
                        io.publish_markers(k, &formation, &rec, &mut io_counters)?;
                        io.publish_tf(k, &rec, &mut io_counters)?;
                        peak = peak.max(record::max_error(&rec));
                        if out.dir.is_some() {
                            out.history.push(&rec);
                        }
                        if first.is_none() {
                            first = Some(rec.clone());
                        }
                        last = Some(rec);
                        done_steps = k;
                    }
                    Action::Publish(PlantStep::Stop(r)) => {
                        if let Err(why) = r {
                            aborted = Some(why);
                        }
                        break 'run;
                    }
                }
            }
            // real time: the step just published is applied now (lockstep: nothing to do)
            if published {
                published = false;
                list = machine.published();
            }
        }
        let deadline = machine.poll_timeout();
        let wake = t0_tokio + Duration::from_secs_f64(deadline.unwrap_or(1e9).max(0.0));
        tokio::select! {
            _ = &mut shutdown => {
                aborted = Some(format!("interrupted at step {}", machine.step()));
                break 'run;
            }
            ev = rx.recv() => {
                let Some(ev) = ev else { break 'run };
                // the time of arrival, before the recording's serialization of the input
                let arrived = now();
                let k = machine.step();
                let input = match ev {
                    Ev::Command(i, r) => {
                        if let Ok(m) = &r {
                            io.record_input(k, |ch| &ch.cmd[i], &m.header.stamp, m)?;
                        }
                        PlantInput::Command { agent: i, sample: r }
                    }
                    Ev::Steering(r) => {
                        if let Ok(m) = &r {
                            io.record_input(k, |ch| &ch.steering, &m.header.stamp, m)?;
                        }
                        PlantInput::Steering(r)
                    }
                };
                actions = machine.on_input(arrived, input);
            }
            _ = tokio::time::sleep_until(wake), if deadline.is_some() => {
                actions = machine.on_tick(now());
            }
            _ = diag_tick.tick() => {
                if let Some(p) = &diagnostics_pub {
                    let mut all = machine.counters().clone();
                    all.add(&io_counters);
                    let status = diagnostics::status(&rn.fqn(), &hardware_id, &all, &reported, &machine.health());
                    reported = all;
                    if p.publish(diagnostics::array(diagnostics::wall_stamp(), vec![status])).is_err() {
                        io_counters.bump(Reason::PublishFailed);
                    }
                }
            }
        }
    }
    let wall = started.elapsed().as_secs_f64();
    // the moment the run ends for the other nodes: their inputs stop now, so the timeouts they
    // count after this line are the end of the run
    log.info(&format!(
        "stepping ended after step {done_steps} ({})",
        aborted.as_deref().unwrap_or("completed")
    ));
    if let Some(w) = out.csv.as_mut() {
        w.flush()
            .map_err(|e| Error::runtime(format!("writing trajectory.csv: {e}")))?;
    }
    let mut files = vec!["trajectory.csv".to_string()];
    let mut recording = None;
    if let Some(mut bag) = io.bag.borrow_mut().take() {
        let t = Instant::now();
        let size = bag.rec.finish()?;
        let finish = t.elapsed().as_secs_f64();
        let seconds = bag.seconds;
        let names: Vec<String> = bag
            .rec
            .files()
            .iter()
            .map(|(p, _)| {
                p.file_name()
                    .map_or_else(String::new, |f| f.to_string_lossy().into_owned())
            })
            .collect();
        let what = match (bag.rec.files(), names.last()) {
            ([(first, _), _, ..], Some(last)) => {
                format!("{} files {} ... {last}", names.len(), first.display())
            }
            _ => bag.rec.path().display().to_string(),
        };
        log.info(&format!(
            "wrote {what} ({} messages, {size} bytes; {seconds:.3} s on the step loop, {finish:.3} s waiting for the writer at the end)",
            bag.rec.messages()
        ));
        files.extend(names.iter().cloned());
        recording = Some(RecordingSummary {
            files: names,
            messages: bag.rec.messages(),
            bytes: size,
            payload_bytes: bag.rec.payload_bytes(),
            write_seconds: seconds,
            finish_seconds: finish,
        });
    }
    let figures = match (&first, &last) {
        (Some(f), Some(l)) => record::summary(f, l, done_steps as usize, peak),
        _ => SimSummary {
            steps: 0,
            final_time: 0.0,
            initial_steering_point: V3::zeros(),
            final_steering_point: V3::zeros(),
            max_final_formation_error: 0.0,
            peak_formation_error: 0.0,
        },
    };
    if let Some(dir) = &out.dir {
        let result = SimResult {
            dof,
            dt,
            edges: edges.clone(),
            records: std::mem::replace(&mut out.history, record::Thinned::new(2)).into_vec(),
            summary: figures.clone(),
        };
        let source = std::path::Path::new(&formation.source)
            .file_name()
            .map_or(formation.source.clone(), |f| {
                f.to_string_lossy().into_owned()
            });
        let title = format!("{} ({source})", scenario.name);
        for name in plot::write(dir, &result, &title)? {
            files.push(name.into());
        }
        log.info(&format!(
            "wrote the figures {:?} in {}",
            plot::FILES,
            dir.display()
        ));
    }
    files.push("summary.json".into());
    let mut counters = machine.counters().clone();
    counters.add(&io_counters);
    let reference = steering_reference(&scenario, &figures.initial_steering_point);
    let summary = RunSummary {
        scenario: scenario.name.clone(),
        config: formation.source.clone(),
        mode: if realtime { "realtime" } else { "lockstep" }.to_string(),
        completed: aborted.is_none() && last.is_some(),
        stopped: aborted.clone(),
        agents: n,
        dof,
        dt,
        steps: figures.steps,
        final_time: figures.final_time,
        final_formation_error: figures.max_final_formation_error,
        peak_formation_error: figures.peak_formation_error,
        initial_steering_point: vec_dof(&figures.initial_steering_point, dof),
        final_steering_point: vec_dof(&figures.final_steering_point, dof),
        steering_point_reference: vec_dof(&reference, dof),
        final_steering_point_error: (figures.final_steering_point - reference).norm(),
        wall_time_s: wall,
        steps_per_second: if wall > 0.0 {
            figures.steps as f64 / wall
        } else {
            0.0
        },
        counters: counters.to_map(),
        command_latency: machine.latency().summary(),
        csv: "trajectory.csv".into(),
        recording,
        files,
    };
    write_summary(&out, &summary, &log)?;
    match aborted {
        Some(why) => Err(Error::runtime(why)),
        None => {
            log.info(&format!(
                "done: {} steps in {wall:.2} s ({:.0} steps/s), final formation error {:.3e} m, final steering point {:?}",
                summary.steps,
                summary.steps_per_second,
                summary.final_formation_error,
                summary.final_steering_point
            ));
            Ok(())
        }
    }
}

fn main() {
    formation_ros::main_with(PROGRAM, run)
}

#[cfg(test)]
mod tests {
    use super::odometry_due;

    #[test]
    fn odometry_is_staggered_by_agent_and_keeps_each_agents_period() {
        // N = 100 at every 25th step: 4 messages every step, each agent every 25 steps
        for k in 0..100u64 {
            let due: Vec<usize> = (0..100).filter(|&i| odometry_due(k, i, 25)).collect();
            assert_eq!(due.len(), 4, "step {k}: {due:?}");
        }
        for i in 0..100 {
            let steps: Vec<u64> = (0..100u64).filter(|&k| odometry_due(k, i, 25)).collect();
            assert_eq!(steps.len(), 4, "agent {i}");
            assert!(
                steps.windows(2).all(|w| w[1] - w[0] == 25),
                "agent {i}: {steps:?}"
            );
            assert_eq!(steps[0], i as u64 % 25);
        }
        // every step: every agent every step
        assert!((0..10u64).all(|k| (0..7).all(|i| odometry_due(k, i, 1))));
        // N = 3 with every 4: agents 1-3 at steps 0-2, none at step 3
        let per_step: Vec<usize> = (0..4u64)
            .map(|k| (0..3).filter(|&i| odometry_due(k, i, 4)).count())
            .collect();
        assert_eq!(per_step, vec![1, 1, 1, 0]);
    }
}
