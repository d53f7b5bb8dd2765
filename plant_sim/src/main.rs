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
//!   `--stale-after` seconds is counted stale.
//!
//! Every step is recorded to `<out>/trajectory.csv` (`formation_core::sim::trajectory_csv`'s
//! format) and the run's figures to `<out>/summary.json`. With `--record` (the default) every
//! message the plant publishes (clock, measurements, steering point, odometry, markers) and
//! every message it receives (each agent's `cmd_accel`, the pilot's steering command) goes to
//! `<out>/run.mcap` (`formation_ros::bag`: ros2 profile, CDR bytes as published, log and
//! publish times in simulated ns; received messages are logged at the step they arrived in).
//! At the end, `trajectories.svg`, `formation_errors.svg` and `positions.svg`
//! (`formation_ros::plot`) are drawn from the recorded steps. On Ctrl-C or a stalled step the
//! files are still completed (CSV flushed, MCAP summary written, figures drawn).

use std::cell::RefCell;
use std::collections::BTreeMap;
use std::io::Write;
use std::time::{Duration, Instant};

use formation_core::config::{self, Scenario};
use formation_core::pilot::SteeringCommand as CoreSteering;
use formation_core::plant::Plant;
use formation_core::sim::{SimResult, SimSummary, StepRecord};
use formation_core::vstruct::VirtualStructure;
use formation_core::Formation;
use formation_msgs::{
    AccelStamped, Clock, ColorRGBA, Header, Marker, MarkerArray, Odometry, Point, RosMessage,
    SteeringCommand, Time, Vector3, Vector3Stamped,
};
use formation_ros::bag::{Channel, Recorder};
use formation_ros::context::{create_context, DdsEnv};
use formation_ros::convert::{self, StepClock};
use formation_ros::counters::Counters;
use formation_ros::logging::Logger;
use formation_ros::matched::Subscribers;
use formation_ros::node::{self, RosNode};
use formation_ros::ros_args::CommandLine;
use formation_ros::settings::{self, Kind, Settings, Spec};
use formation_ros::{load, plot, qos, record, topics, Error, Result};
use nalgebra::Vector3 as V3;
use ros2_client::Publisher;
use tokio::sync::mpsc;

const PROGRAM: &str = "plant_sim";
const ABOUT: &str = "plant_sim: simulated double integrators, sensors and time of the formation.";

const SPECS: &[Spec] = &[
    Spec {
        name: "config",
        kind: Kind::String,
        default: "config/paper_case.yaml",
        help: "formation file",
    },
    Spec {
        name: "scenario",
        kind: Kind::String,
        default: "sim2",
        help: "scenario of the formation file (initial state, disturbances, noise, duration)",
    },
    Spec {
        name: "duration",
        kind: Kind::Double,
        default: "0",
        help: "length of the run, s (0: the scenario's)",
    },
    Spec {
        name: "out",
        kind: Kind::String,
        default: "",
        help: "directory for trajectory.csv, summary.json, run.mcap and the SVG figures (empty: write nothing)",
    },
    Spec {
        name: "record",
        kind: Kind::Bool,
        default: "true",
        help: "record every published and received message to <out>/run.mcap",
    },
    Spec {
        name: "realtime",
        kind: Kind::Bool,
        default: "false",
        help: "real-time mode: step on the wall clock, hold the last commands (default: lockstep)",
    },
    Spec {
        name: "stale_after",
        kind: Kind::Double,
        default: "0.05",
        help: "real time: a command older than this (s) is counted stale",
    },
    Spec {
        name: "step_timeout",
        kind: Kind::Double,
        default: "10",
        help: "lockstep: give up when a step's inputs are not all in after this long, s",
    },
    Spec {
        name: "startup_timeout",
        kind: Kind::Double,
        default: "60",
        help: "lockstep: the same for the first step (discovery of every node), s",
    },
    Spec {
        name: "markers_every",
        kind: Kind::Integer,
        default: "10",
        help: "publish /formation/markers every this many steps (0: never)",
    },
    Spec {
        name: "odom_every",
        kind: Kind::Integer,
        default: "1",
        help: "publish /agent_<i>/odom and the steering point odometry every this many steps",
    },
    Spec {
        name: "inject_nan_at",
        kind: Kind::Integer,
        default: "-1",
        help:
            "test: at this step publish a NaN measurement and steering point before the valid ones",
    },
    Spec {
        name: "parameter_services",
        kind: Kind::Bool,
        default: "true",
        help: "offer the rcl_interfaces parameter services (ros2 param ...)",
    },
];

enum Input {
    Command(usize, std::result::Result<AccelStamped, String>),
    Steering(std::result::Result<SteeringCommand, String>),
}

const LIMIT: Duration = Duration::from_secs(1);

struct Outputs {
    csv: Option<std::io::BufWriter<std::fs::File>>,
    dir: Option<std::path::PathBuf>,
    /// Every step, for the figures (kept only when there is an output directory).
    history: Vec<StepRecord>,
}

/// The MCAP channels of the plant's topics (the order of the publishers).
struct Channels {
    clock: Channel<Clock>,
    measurements: Vec<Channel<Vector3Stamped>>,
    steering_point: Channel<Odometry>,
    odom: Vec<Channel<Odometry>>,
    markers: Channel<MarkerArray>,
    cmd: Vec<Channel<AccelStamped>>,
    steering: Channel<SteeringCommand>,
}

/// The recording: the file, its channels and the time spent writing it.
struct Bag {
    rec: Recorder,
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
    clock_pub: Publisher<Clock>,
    odom_every: u64,
    markers_every: u64,
    inject: Option<u64>,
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
            c.bump("viewer_writes_without_subscriber");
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
            c.bump("publish_failed");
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
            let bad = convert::odometry(stamp, "steering_point", &V3::new(f64::NAN, 0.0, 0.0), &vs);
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
            c.bump("injected_nan");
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
                convert::odometry(stamp, "steering_point", &ps, &vs),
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
        self.emit(
            "/clock",
            &self.clock_pub,
            |ch| &ch.clock,
            stamp,
            Clock { clock: stamp },
            c,
            &mut queue,
            true,
        );
        if self.odom_every > 0 && k.is_multiple_of(self.odom_every) {
            for (i, p) in self.odom.iter().enumerate() {
                let o = convert::odometry(
                    stamp,
                    &format!("agent_{}", i + 1),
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
                    ns: ns.to_string(),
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

fn write_summary(out: &Outputs, value: &serde_json::Value, log: &Logger) -> Result<()> {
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

fn vec_dof(v: &V3<f64>, dof: usize) -> serde_json::Value {
    serde_json::Value::from(v.iter().take(dof).copied().collect::<Vec<f64>>())
}

/// The reference of the steering point: the steering controller's, else where it started.
fn steering_reference(scenario: &Scenario, initial: &V3<f64>) -> V3<f64> {
    match &scenario.pilot {
        config::Pilot::Steering { reference, .. } => *reference,
        _ => *initial,
    }
}

async fn run() -> Result<()> {
    let cl = CommandLine::from_env()?;
    if settings::wants_help(&cl) {
        println!("{}", settings::help(PROGRAM, ABOUT, SPECS));
        return Ok(());
    }
    let (ns, name) = node::identity(&cl.ros, "plant_sim");
    let settings = Settings::resolve(SPECS, &cl, &[node::fqn(&ns, &name)])?;
    let formation = load::formation(settings.string("config"))?;
    let scenario = load::scenario(&formation, settings.string("scenario"))?;
    let dt = formation.sample_time;
    let clock = StepClock::new(dt);
    let duration = match settings.double("duration") {
        0.0 => scenario.duration,
        d if d.is_finite() && d > 0.0 => d,
        d => {
            return Err(Error::config(format!(
                "duration must be > 0 s (or 0: the scenario's), got {d}"
            )))
        }
    };
    let steps = ((duration / dt).round() as u64).max(1);
    let mut plant = Plant::new(&formation, &scenario, dt)?;
    let realtime = settings.boolean("realtime");
    let n = formation.agents();
    let dof = formation.dof;
    let every = |name: &str| -> Result<u64> {
        u64::try_from(settings.integer(name)).map_err(|_| {
            Error::config(format!(
                "{name} must be >= 0, got {}",
                settings.integer(name)
            ))
        })
    };
    let (odom_every, markers_every) = (every("odom_every")?, every("markers_every")?);
    let timeout = |name: &str| -> Result<Duration> {
        let s = settings.double(name);
        if s.is_finite() && s > 0.0 {
            Ok(Duration::from_secs_f64(s))
        } else {
            Err(Error::config(format!("{name} must be > 0 s, got {s}")))
        }
    };
    let (step_timeout, startup_timeout) = (timeout("step_timeout")?, timeout("startup_timeout")?);
    let stale_steps = (settings.double("stale_after") / dt).round().max(1.0) as u64;

    let mut out = Outputs {
        csv: None,
        dir: None,
        history: Vec::new(),
    };
    if !settings.string("out").is_empty() {
        let dir = std::path::PathBuf::from(settings.string("out"));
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
        Some(dir) if settings.boolean("record") => Some(Recorder::create(dir.join("run.mcap"))?),
        _ => None,
    };

    let env = DdsEnv::from_env()?;
    let ctx = create_context(&env)?;
    // before any writer exists, so that no match is missed
    let subscribers = Subscribers::track(&ctx);
    let mut rn = RosNode::new(&ctx, &ns, &name, &cl.ros, &settings, &[])?;
    let log = rn.log.clone();
    log.info(&env.describe());
    let edges = formation.graph.edges();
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
    let clock_pub = rn.publisher::<Clock>(topics::CLOCK, qos::CLOCK)?;
    let bag = match recorder {
        Some(mut rec) => {
            let sensor = qos::data(realtime, true);
            let command = qos::data(realtime, false);
            let mut ch = Channels {
                clock: rec.channel(topics::CLOCK, &qos::CLOCK)?,
                measurements: Vec::new(),
                steering_point: rec.channel(topics::STEERING_POINT, &sensor)?,
                odom: Vec::new(),
                markers: rec.channel(topics::MARKERS, &qos::VIEWER)?,
                cmd: Vec::new(),
                steering: rec.channel(topics::STEERING, &command)?,
            };
            for &(i, j) in &edges {
                ch.measurements
                    .push(rec.channel(&topics::relative_position(i + 1, j + 1), &sensor)?);
            }
            for i in 1..=n {
                ch.odom.push(rec.channel(&topics::odom(i), &qos::VIEWER)?);
            }
            for i in 1..=n {
                ch.cmd.push(rec.channel(&topics::cmd_accel(i), &command)?);
            }
            Some(Bag {
                rec,
                ch,
                seconds: 0.0,
            })
        }
        None => None,
    };
    let (tx, mut rx) = mpsc::unbounded_channel();
    for i in 0..n {
        let sub =
            rn.subscription::<AccelStamped>(&topics::cmd_accel(i + 1), qos::data(realtime, false))?;
        node::forward(sub, tx.clone(), move |r| Input::Command(i, r));
    }
    let sub = rn.subscription::<SteeringCommand>(topics::STEERING, qos::data(realtime, false))?;
    node::forward(sub, tx, Input::Steering);
    if settings.boolean("parameter_services") {
        rn.spawn_parameter_services()?;
    }
    log.info(&format!(
        "scenario `{}` of {}: {n} agents, dof {dof}, dt {dt} s, {steps} steps ({duration} s), {} mode; {}",
        scenario.name,
        formation.source,
        if realtime { "real-time" } else { "lockstep" },
        settings.summary()
    ));
    let io = Io {
        clock,
        bag: RefCell::new(bag),
        edges: edges.clone(),
        measurements,
        steering_point,
        odom,
        markers,
        clock_pub,
        odom_every,
        markers_every,
        inject: u64::try_from(settings.integer("inject_nan_at")).ok(),
        steering_first: !realtime,
        subscribers,
        log: log.clone(),
    };

    let mut counters = Counters::default();
    let mut first: Option<StepRecord> = None;
    let mut last: Option<StepRecord> = None;
    let mut peak = 0.0f64;
    let mut started = Instant::now();
    let shutdown = formation_ros::shutdown_signal();
    tokio::pin!(shutdown);
    let mut held: Vec<Option<(u64, V3<f64>)>> = vec![None; n];
    let mut latest_steering: Option<(u64, CoreSteering)> = None;
    let mut interval = tokio::time::interval(Duration::from_secs_f64(dt));
    interval.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    let mut k: u64 = 0;
    let mut aborted: Option<String> = None;

    // one step's bookkeeping, the same in both modes
    let finish_step = |k: u64,
                       plant: &mut Plant,
                       u: Vec<V3<f64>>,
                       steering: CoreSteering,
                       out: &mut Outputs,
                       counters: &mut Counters|
     -> Result<StepRecord> {
        let (ps, vs) = plant.steering_point();
        let rec = StepRecord {
            t: plant.time(),
            p: plant.positions().to_vec(),
            v: plant.velocities().to_vec(),
            u: u.clone(),
            steering_point: ps,
            steering_velocity: vs,
            steering,
            formation_errors: record::formation_errors(&formation, plant.positions(), &steering),
        };
        csv_write(out, &record::csv_rows(dof, dt, &rec, k == 0))?;
        if out.dir.is_some() {
            out.history.push(rec.clone());
        }
        io.publish_markers(k, &formation, &rec, counters)?;
        if k < steps {
            plant.step(&u)?;
        }
        Ok(rec)
    };

    let absorb = |ev: Input,
                  k: u64,
                  held: &mut Vec<Option<(u64, V3<f64>)>>,
                  latest_steering: &mut Option<(u64, CoreSteering)>,
                  counters: &mut Counters|
     -> Result<()> {
        match &ev {
            Input::Command(i, Ok(m)) => io.record_input(k, |ch| &ch.cmd[*i], &m.header.stamp, m)?,
            Input::Steering(Ok(m)) => io.record_input(k, |ch| &ch.steering, &m.header.stamp, m)?,
            _ => {}
        }
        match ev {
            Input::Command(i, r) => match r.map_err(|e| format!("unreadable: {e}")).and_then(|m| {
                let kk = clock
                    .step_of(&m.header.stamp)
                    .ok_or_else(|| "stamp off the sample grid".to_string())?;
                Ok((kk, convert::command(&m)?))
            }) {
                Ok((kk, u)) => {
                    if held[i].is_none_or(|(hk, _)| kk >= hk) {
                        held[i] = Some((kk, u));
                    } else {
                        counters.bump("late_command");
                    }
                }
                Err(e) => {
                    counters.bump("dropped_command");
                    log.warn_limited("cmd", LIMIT, || {
                        format!("dropped a command of agent {}: {e}", i + 1)
                    });
                }
            },
            Input::Steering(r) => match r.and_then(|m| {
                let kk = clock
                    .step_of(&m.header.stamp)
                    .ok_or_else(|| "stamp off the sample grid".to_string())?;
                Ok((kk, convert::steering(&m)?))
            }) {
                Ok((kk, st)) => {
                    if latest_steering.is_none_or(|(lk, _)| kk >= lk) {
                        *latest_steering = Some((kk, st));
                    }
                }
                Err(_) => counters.bump("dropped_steering"),
            },
        }
        Ok(())
    };
    if realtime {
        // warm-up: step 0 is published again every 50 ms until every agent and the pilot
        // answered it (or the start-up timeout), so the wall clock starts with all nodes matched
        log.info("real time: warming up (step 0 repeated until every node answered)");
        let deadline = tokio::time::Instant::now() + startup_timeout;
        'warm: while held.iter().any(|h| h.is_none()) || latest_steering.is_none() {
            if tokio::time::Instant::now() >= deadline {
                log.warn("real time: not every node answered step 0 before the start-up timeout; starting anyway");
                break;
            }
            io.publish_inputs(0, &plant, &mut counters)?;
            let until = tokio::time::Instant::now() + Duration::from_millis(50);
            loop {
                tokio::select! {
                    _ = &mut shutdown => { aborted = Some("interrupted while warming up".to_string()); break 'warm; }
                    _ = tokio::time::sleep_until(until) => break,
                    ev = rx.recv() => match ev {
                        Some(ev) => absorb(ev, 0, &mut held, &mut latest_steering, &mut counters)?,
                        None => break 'warm,
                    },
                }
            }
        }
        log.info("real time: stepping on the wall clock");
        started = Instant::now();
        interval.reset_immediately();
        'rt: while aborted.is_none() && k <= steps {
            tokio::select! {
                _ = &mut shutdown => { aborted = Some(format!("interrupted at step {k}")); break 'rt; }
                ev = rx.recv() => {
                    let Some(ev) = ev else { break 'rt };
                    absorb(ev, k, &mut held, &mut latest_steering, &mut counters)?;
                }
                tick = interval.tick() => {
                    if tick.elapsed() > Duration::from_secs_f64(dt) { counters.bump("overrun"); }
                    io.publish_inputs(k, &plant, &mut counters)?;
                    let mut u = Vec::with_capacity(n);
                    for (i, h) in held.iter().enumerate() {
                        match h {
                            Some((hk, ui)) => {
                                if hk + stale_steps < k {
                                    counters.bump("stale_command");
                                    log.warn_limited("stale", LIMIT, || format!("the command of agent {} (step {hk}) is stale at step {k}", i + 1));
                                }
                                u.push(*ui);
                            }
                            None => { counters.bump("no_command_yet"); u.push(V3::zeros()); }
                        }
                    }
                    let s = latest_steering.map(|(_, s)| s).unwrap_or_default();
                    let rec = finish_step(k, &mut plant, u, s, &mut out, &mut counters)?;
                    peak = peak.max(record::max_error(&rec));
                    if first.is_none() { first = Some(rec.clone()); }
                    last = Some(rec);
                    k += 1;
                }
            }
        }
    } else {
        'lock: while k <= steps {
            io.publish_inputs(k, &plant, &mut counters)?;
            if k == 0 {
                log.info("lockstep: step 0 published, waiting for the pilot and every agent");
            }
            let mut u: BTreeMap<usize, V3<f64>> = BTreeMap::new();
            let mut steering: Option<CoreSteering> = None;
            let deadline = tokio::time::Instant::now()
                + if k == 0 {
                    startup_timeout
                } else {
                    step_timeout
                };
            while u.len() < n || steering.is_none() {
                let ev = tokio::select! {
                    _ = &mut shutdown => { aborted = Some(format!("interrupted at step {k}")); break 'lock; }
                    _ = tokio::time::sleep_until(deadline) => {
                        let missing: Vec<usize> = (1..=n).filter(|i| !u.contains_key(&(i - 1))).collect();
                        aborted = Some(format!(
                            "lockstep stalled at step {k} (t = {} s): after {:?} no command from agents {missing:?}{}",
                            clock.time(k),
                            if k == 0 { startup_timeout } else { step_timeout },
                            if steering.is_none() { " and no steering command from the pilot" } else { "" }
                        ));
                        break 'lock;
                    }
                    ev = rx.recv() => match ev { Some(ev) => ev, None => break 'lock },
                };
                match ev {
                    Input::Command(i, r) => {
                        let m = match r {
                            Ok(m) => {
                                io.record_input(k, |ch| &ch.cmd[i], &m.header.stamp, &m)?;
                                m
                            }
                            Err(e) => {
                                counters.bump("dropped_command_unreadable");
                                log.warn_limited("cmd_unreadable", LIMIT, || {
                                    format!("dropped an unreadable command of agent {}: {e}", i + 1)
                                });
                                continue;
                            }
                        };
                        match clock.step_of(&m.header.stamp) {
                            Some(kk) if kk == k => match convert::command(&m) {
                                Ok(ui) => {
                                    if u.insert(i, ui).is_some() {
                                        counters.bump("duplicate_command");
                                    }
                                }
                                Err(e) => {
                                    counters.bump("dropped_command_invalid");
                                    log.warn_limited("cmd_invalid", LIMIT, || {
                                        format!(
                                            "dropped the command of agent {} at step {k}: {e}",
                                            i + 1
                                        )
                                    });
                                }
                            },
                            Some(kk) if kk < k => counters.bump("late_command"),
                            other => {
                                counters.bump("dropped_command_unexpected_stamp");
                                log.warn_limited("cmd_stamp", LIMIT, || format!("dropped a command of agent {} for step {other:?} while at step {k}", i + 1));
                            }
                        }
                    }
                    Input::Steering(r) => {
                        let m = match r {
                            Ok(m) => {
                                io.record_input(k, |ch| &ch.steering, &m.header.stamp, &m)?;
                                m
                            }
                            Err(_) => {
                                counters.bump("dropped_steering_unreadable");
                                continue;
                            }
                        };
                        match clock.step_of(&m.header.stamp) {
                            Some(kk) if kk == k => match convert::steering(&m) {
                                Ok(s) => {
                                    steering = Some(s);
                                }
                                Err(_) => counters.bump("dropped_steering_invalid"),
                            },
                            Some(kk) if kk < k => counters.bump("late_steering"),
                            _ => counters.bump("dropped_steering_unexpected_stamp"),
                        }
                    }
                }
            }
            if k == 0 {
                log.info("lockstep: every node answered step 0, running");
                started = Instant::now();
            }
            let u: Vec<V3<f64>> = (0..n).map(|i| u[&i]).collect();
            let rec = finish_step(
                k,
                &mut plant,
                u,
                steering.expect("loop condition"),
                &mut out,
                &mut counters,
            )?;
            peak = peak.max(record::max_error(&rec));
            if first.is_none() {
                first = Some(rec.clone());
            }
            last = Some(rec);
            k += 1;
        }
    }
    let wall = started.elapsed().as_secs_f64();
    if let Some(w) = out.csv.as_mut() {
        w.flush()
            .map_err(|e| Error::runtime(format!("writing trajectory.csv: {e}")))?;
    }
    let done = k.saturating_sub(1);
    let mut files = vec![serde_json::Value::from("trajectory.csv")];
    let mut recording = serde_json::Value::Null;
    if let Some(mut bag) = io.bag.borrow_mut().take() {
        let t = Instant::now();
        let size = bag.rec.finish()?;
        let seconds = bag.seconds + t.elapsed().as_secs_f64();
        log.info(&format!(
            "wrote {} ({} messages, {size} bytes, {seconds:.3} s writing)",
            bag.rec.path().display(),
            bag.rec.messages()
        ));
        files.push("run.mcap".into());
        recording = serde_json::json!({
            "file": "run.mcap",
            "messages": bag.rec.messages(),
            "bytes": size,
            "payload_bytes": bag.rec.payload_bytes(),
            "write_seconds": seconds,
        });
    }
    if let Some(dir) = &out.dir {
        let result = SimResult {
            dof,
            dt,
            edges: edges.clone(),
            records: std::mem::take(&mut out.history),
            summary: match (&first, &last) {
                (Some(f), Some(l)) => record::summary(f, l, done as usize, peak),
                _ => SimSummary {
                    steps: 0,
                    final_time: 0.0,
                    initial_steering_point: V3::zeros(),
                    final_steering_point: V3::zeros(),
                    max_final_formation_error: 0.0,
                    peak_formation_error: 0.0,
                },
            },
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
    let summary = match (&first, &last) {
        (Some(f), Some(l)) => {
            let s = record::summary(f, l, done as usize, peak);
            let reference = steering_reference(&scenario, &s.initial_steering_point);
            serde_json::json!({
                "scenario": scenario.name,
                "config": formation.source,
                "mode": if realtime { "realtime" } else { "lockstep" },
                "completed": aborted.is_none(),
                "agents": n,
                "dof": dof,
                "dt": dt,
                "steps": s.steps,
                "final_time": s.final_time,
                "final_formation_error": s.max_final_formation_error,
                "peak_formation_error": s.peak_formation_error,
                "initial_steering_point": vec_dof(&s.initial_steering_point, dof),
                "final_steering_point": vec_dof(&s.final_steering_point, dof),
                "steering_point_reference": vec_dof(&reference, dof),
                "final_steering_point_error": (s.final_steering_point - reference).norm(),
                "wall_time_s": wall,
                "steps_per_second": if wall > 0.0 { s.steps as f64 / wall } else { 0.0 },
                "counters": counters.to_json(),
                "csv": "trajectory.csv",
                "recording": recording,
                "files": files,
            })
        }
        _ => {
            serde_json::json!({"scenario": scenario.name, "completed": false, "steps": 0, "counters": counters.to_json(), "recording": recording, "files": files})
        }
    };
    write_summary(&out, &summary, &log)?;
    match aborted {
        Some(why) => Err(Error::runtime(why)),
        None => {
            log.info(&format!(
                "done: {} steps in {wall:.2} s ({:.0} steps/s), final formation error {:.3e} m, final steering point {}",
                done,
                done as f64 / wall.max(1e-9),
                summary["final_formation_error"].as_f64().unwrap_or(f64::NAN),
                summary["final_steering_point"]
            ));
            Ok(())
        }
    }
}

fn main() {
    formation_ros::main_with(PROGRAM, run)
}
