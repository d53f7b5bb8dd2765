//! `bench_probe`: the DDS measurements of `scripts/bench_runtime.sh`. Run it only inside a
//! private network namespace (the script does).
//!
//! * `bench_probe pong QOS` echoes every `geometry_msgs/msg/AccelStamped` of `/bench/ping` on
//!   `/bench/pong`, until SIGINT/SIGTERM.
//! * `bench_probe ping QOS SAMPLES` sends SAMPLES pings one at a time (after 200 unrecorded
//!   warm-up pings) and prints the round trips (`rtt_p50_us`, `rtt_p99_us`, ...) as
//!   `key value` lines. QOS is `lockstep` or `realtime`: the profile of the command topics
//!   (`cmd_accel`) in that mode, on both topics and both ends, in the same tokio current-thread
//!   runtime and subscription stream that the nodes use.
//! * `bench_probe rtlat CONFIG` listens to every `relative_position` and `cmd_accel` topic of
//!   the formation with the real-time profiles, stamps each arrival with the monotonic clock,
//!   and on SIGINT/SIGTERM prints the loop latency: for agent i and step k, the arrival of
//!   u_i stamped t_k minus the first arrival of any measurement stamped t_k (`lat_*`, the plant
//!   publishing step k -> the command of step k, both seen one DDS hop later by this process),
//!   and minus the arrival of the last of agent i's own measurements of step k (`set_*`). Step 0
//!   (repeated while the plant warms up) is left out.
//!
//! Two references of the machine itself, no DDS, so that benchmark runs on different machines
//! can be put side by side (`scripts/bench_runtime.sh --only ref`):
//!
//! * `bench_probe cpuref CONFIG GAINS SCENARIO STEPS` runs the in-process simulation
//!   (`formation_core::sim::simulate`, one thread) of the scenario for STEPS steps, three times,
//!   and prints the fastest as `cpuref_steps_per_s` and `cpuref_us_per_agent_step`: the
//!   controller and plant arithmetic of the runtime with no messaging;
//! * `bench_probe pipe SAMPLES` starts a copy of itself (`pipe-echo`) and sends one byte at a
//!   time through a pipe to it and back, SAMPLES times after 1000 unrecorded ones, and prints
//!   the round trips (`pipe_p50_us`, ...): two cross-process wake-ups, the operating system's
//!   (and the hypervisor's) share of every DDS hop.

use std::collections::HashMap;
use std::time::{Duration, Instant};

use formation_msgs::{AccelStamped, Header, Time, Vector3Stamped};
use formation_ros::context::{create_context, DdsEnv};
use formation_ros::convert::StepClock;
use formation_ros::{load, node, qos, topics};
use futures::StreamExt;
use ros2_client::{
    Context, MessageTypeName, Name, Node, NodeName, NodeOptions, Publisher, QosProfile,
    Subscription,
};

fn usage() -> ! {
    eprintln!(
        "usage: bench_probe pong QOS | ping QOS SAMPLES | rtlat CONFIG | cpuref CONFIG GAINS \
         SCENARIO STEPS | pipe SAMPLES   (QOS: lockstep|realtime)"
    );
    std::process::exit(2)
}

fn command_qos(name: &str) -> QosProfile {
    match name {
        "lockstep" => qos::LOCKSTEP,
        "realtime" => qos::REALTIME_COMMAND,
        _ => usage(),
    }
}

fn new_node(ctx: &Context, name: &str) -> Node {
    ctx.new_node(
        NodeName::new("/", name).expect("node name"),
        NodeOptions::new().start_parameter_services(false),
    )
    .expect("node")
}

fn topic<T: formation_msgs::RosMessage>(
    node: &mut Node,
    name: &str,
    q: &QosProfile,
) -> ros2_client::dds::rustdds::Topic {
    let (ns, base) = topics::split(name);
    node.create_topic(
        &Name::new(&ns, &base).expect("topic name"),
        MessageTypeName::new(T::PACKAGE, T::NAME),
        q,
    )
    .expect("topic")
}

fn publisher<T: formation_msgs::RosMessage>(
    node: &mut Node,
    name: &str,
    q: QosProfile,
) -> Publisher<T> {
    let t = topic::<T>(node, name, &q);
    node.create_publisher(&t, Some(q)).expect("publisher")
}

fn subscription<T: formation_msgs::RosMessage + 'static>(
    node: &mut Node,
    name: &str,
    q: QosProfile,
) -> Subscription<T> {
    let t = topic::<T>(node, name, &q);
    node.create_subscription(&t, Some(q)).expect("subscription")
}

fn ping_msg(seq: u32) -> AccelStamped {
    AccelStamped {
        header: Header {
            stamp: Time {
                sec: seq as i32,
                nanosec: 0,
            },
            frame_id: "world".into(),
        },
        ..AccelStamped::default()
    }
}

fn percentile(sorted: &[f64], p: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let i = ((p / 100.0) * (sorted.len() - 1) as f64).round() as usize;
    sorted[i.min(sorted.len() - 1)]
}

fn print_stats(prefix: &str, mut v: Vec<f64>) {
    v.sort_by(|a, b| a.total_cmp(b));
    println!("{prefix}_samples {}", v.len());
    for (name, p) in [("p50", 50.0), ("p90", 90.0), ("p99", 99.0), ("max", 100.0)] {
        println!("{prefix}_{name}_us {:.1}", percentile(&v, p));
    }
}

async fn pong(q: QosProfile) {
    let ctx = create_context(&DdsEnv::from_env().expect("environment")).expect("context");
    let mut node = new_node(&ctx, "bench_pong");
    let sub = subscription::<AccelStamped>(&mut node, "/bench/ping", q.clone());
    let pubr = publisher::<AccelStamped>(&mut node, "/bench/pong", q);
    let stream = sub.async_stream();
    futures::pin_mut!(stream);
    let shutdown = formation_ros::shutdown_signal();
    tokio::pin!(shutdown);
    loop {
        tokio::select! {
            _ = &mut shutdown => break,
            m = stream.next() => match m {
                Some(Ok((m, _))) => { let _ = pubr.publish(m); }
                Some(Err(e)) => eprintln!("bench_probe pong: unreadable sample: {e}"),
                None => break,
            }
        }
    }
}

async fn ping(q: QosProfile, samples: usize) {
    let ctx = create_context(&DdsEnv::from_env().expect("environment")).expect("context");
    let mut node = new_node(&ctx, "bench_ping");
    let sub = subscription::<AccelStamped>(&mut node, "/bench/pong", q.clone());
    let pubr = publisher::<AccelStamped>(&mut node, "/bench/ping", q);
    let stream = sub.async_stream();
    futures::pin_mut!(stream);
    // discovery: ping until the first answer (every 20 ms, at most 30 s)
    let t0 = Instant::now();
    let mut seq: u32 = 1;
    'discover: loop {
        assert!(
            t0.elapsed() < Duration::from_secs(30),
            "bench_probe ping: no pong within 30 s"
        );
        let _ = pubr.publish(ping_msg(seq));
        let until = tokio::time::Instant::now() + Duration::from_millis(20);
        loop {
            match tokio::time::timeout_at(until, stream.next()).await {
                Err(_) => break,
                Ok(Some(Ok(_))) => break 'discover,
                Ok(_) => {}
            }
        }
        seq += 1;
    }
    let warmup = 200;
    let mut rtts = Vec::with_capacity(samples);
    let mut lost = 0usize;
    for n in 0..warmup + samples {
        seq += 1;
        let start = Instant::now();
        let _ = pubr.publish(ping_msg(seq));
        let deadline = tokio::time::Instant::now() + Duration::from_secs(1);
        let ok = loop {
            match tokio::time::timeout_at(deadline, stream.next()).await {
                Err(_) => break false,
                Ok(Some(Ok((m, _)))) if m.header.stamp.sec == seq as i32 => break true,
                Ok(Some(_)) => {} // an older echo
                Ok(None) => break false,
            }
        };
        let us = start.elapsed().as_secs_f64() * 1e6;
        if n >= warmup {
            if ok {
                rtts.push(us);
            } else {
                lost += 1;
            }
        }
    }
    println!("rtt_lost {lost}");
    print_stats("rtt", rtts);
}

enum Seen {
    Measurement(usize, Time, Instant),
    Command(usize, Time, Instant),
}

async fn rtlat(config: &str) {
    let formation = load::formation(config).expect("formation file");
    let clock = StepClock::new(formation.sample_time);
    let ctx = create_context(&DdsEnv::from_env().expect("environment")).expect("context");
    let mut node = new_node(&ctx, "bench_rtlat");
    let (tx, mut rx) = tokio::sync::mpsc::unbounded_channel();
    let edges = formation.graph.edges();
    for &(i, j) in edges {
        let sub = subscription::<Vector3Stamped>(
            &mut node,
            &topics::relative_position(i + 1, j + 1),
            qos::REALTIME_SENSOR,
        );
        node::forward(sub, tx.clone(), move |r| {
            r.ok()
                .map(|m| Seen::Measurement(i, m.header.stamp, Instant::now()))
        });
    }
    for i in 0..formation.agents() {
        let sub = subscription::<AccelStamped>(
            &mut node,
            &topics::cmd_accel(i + 1),
            qos::REALTIME_COMMAND,
        );
        node::forward(sub, tx.clone(), move |r| {
            r.ok()
                .map(|m| Seen::Command(i, m.header.stamp, Instant::now()))
        });
    }
    drop(tx);
    let needed: Vec<usize> = (0..formation.agents())
        .map(|i| edges.iter().filter(|e| e.0 == i).count())
        .collect();
    // step -> first measurement arrival; (agent, step) -> (count, last arrival)
    let mut first: HashMap<u64, Instant> = HashMap::new();
    let mut sets: HashMap<(usize, u64), (usize, Instant)> = HashMap::new();
    let (mut lat, mut set) = (Vec::new(), Vec::new());
    let mut unmatched = 0usize;
    let shutdown = formation_ros::shutdown_signal();
    tokio::pin!(shutdown);
    loop {
        let seen = tokio::select! {
            _ = &mut shutdown => break,
            s = rx.recv() => match s { Some(Some(s)) => s, Some(None) => continue, None => break },
        };
        match seen {
            Seen::Measurement(i, stamp, at) => {
                let Some(k) = clock.step_of(&stamp) else {
                    continue;
                };
                first.entry(k).or_insert(at);
                let e = sets.entry((i, k)).or_insert((0, at));
                e.0 += 1;
                e.1 = at;
            }
            Seen::Command(i, stamp, at) => {
                let Some(k) = clock.step_of(&stamp) else {
                    continue;
                };
                if k == 0 {
                    continue;
                }
                match first.get(&k) {
                    Some(f) => lat.push(at.duration_since(*f).as_secs_f64() * 1e6),
                    None => unmatched += 1,
                }
                if let Some((c, last)) = sets.get(&(i, k)) {
                    if *c >= needed[i] {
                        set.push(at.duration_since(*last).as_secs_f64() * 1e6);
                    }
                }
                // forget steps well behind
                if k > 200 && k % 100 == 0 {
                    first.retain(|kk, _| *kk + 100 > k);
                    sets.retain(|(_, kk), _| *kk + 100 > k);
                }
            }
        }
    }
    println!("lat_unmatched {unmatched}");
    print_stats("lat", lat);
    print_stats("set", set);
}

fn cpuref(config: &str, gains: &str, scenario: &str, steps: &str) {
    let steps: u32 = steps.parse().unwrap_or_else(|_| usage());
    let f = load::formation(config).unwrap_or_else(|e| fail(&e));
    let g = load::gains(gains, &f).unwrap_or_else(|e| fail(&e));
    let mut sc = load::scenario(&f, scenario).unwrap_or_else(|e| fail(&e));
    sc.duration = f64::from(steps) * f.sample_time;
    let c = g.continuous().unwrap_or_else(|e| fail(&e));
    let mut best = f64::INFINITY;
    for _ in 0..3 {
        let t0 = Instant::now();
        let r = formation_core::sim::simulate(&f, c, &sc, f.sample_time);
        let s = t0.elapsed().as_secs_f64();
        r.unwrap_or_else(|e| fail(&e));
        best = best.min(s);
    }
    println!("cpuref_agents {}", f.agents());
    println!("cpuref_steps_per_s {:.1}", f64::from(steps) / best);
    println!(
        "cpuref_us_per_agent_step {:.2}",
        best * 1e6 / (f64::from(steps) * f.agents() as f64)
    );
}

fn pipe(samples: &str) {
    use std::io::{Read, Write};
    let samples: usize = samples.parse().unwrap_or_else(|_| usage());
    let exe = std::env::current_exe().unwrap_or_else(|e| fail(&e));
    let mut child = std::process::Command::new(exe)
        .arg("pipe-echo")
        .stdin(std::process::Stdio::piped())
        .stdout(std::process::Stdio::piped())
        .spawn()
        .unwrap_or_else(|e| fail(&e));
    let (mut to, mut from) = (child.stdin.take().unwrap(), child.stdout.take().unwrap());
    let mut b = [0u8; 1];
    let mut rtt = Vec::with_capacity(samples);
    for n in 0..samples + 1000 {
        let t0 = Instant::now();
        to.write_all(&b).unwrap_or_else(|e| fail(&e));
        from.read_exact(&mut b).unwrap_or_else(|e| fail(&e));
        if n >= 1000 {
            rtt.push(t0.elapsed().as_secs_f64() * 1e6);
        }
    }
    drop(to);
    let _ = child.wait();
    print_stats("pipe", rtt);
}

fn pipe_echo() {
    use std::io::{Read, Write};
    let (mut i, mut o) = (std::io::stdin().lock(), std::io::stdout().lock());
    let mut b = [0u8; 1];
    while i.read_exact(&mut b).is_ok() {
        if o.write_all(&b).and_then(|()| o.flush()).is_err() {
            break;
        }
    }
}

fn fail(e: &dyn std::fmt::Display) -> ! {
    eprintln!("bench_probe: {e}");
    std::process::exit(1)
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    match args.iter().map(String::as_str).collect::<Vec<_>>()[..] {
        ["cpuref", c, g, s, n] => return cpuref(c, g, s, n),
        ["pipe", n] => return pipe(n),
        ["pipe-echo"] => return pipe_echo(),
        _ => {}
    }
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .expect("runtime");
    match args.iter().map(String::as_str).collect::<Vec<_>>()[..] {
        ["pong", q] => rt.block_on(pong(command_qos(q))),
        ["ping", q, n] => rt.block_on(ping(command_qos(q), n.parse().unwrap_or_else(|_| usage()))),
        ["rtlat", c] => rt.block_on(rtlat(c)),
        _ => usage(),
    }
    drop(rt);
    std::process::exit(0)
}
