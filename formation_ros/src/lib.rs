//! # formation_ros
//!
//! The ROS 2 plumbing that `agent_node`, `pilot_node` and `plant_sim` share, so that the three
//! binaries only move numbers between topics and `formation_core`:
//!
//! * [`ros_args`]: the `--ros-args` convention (`-r __ns:=`, `-r __node:=`, topic remaps,
//!   `-p name:=value`, `--params-file`, `--log-level`);
//! * [`params`]: parameter values and the `node: ros__parameters:` params-file format;
//! * [`param_services`]: the `rcl_interfaces` parameter services of every node (read-only);
//! * [`settings`]: one table of settings per binary, each a flag and a read-only ROS 2
//!   parameter;
//! * [`context`]: the DDS participant (`ROS_DOMAIN_ID`, loopback-only discovery);
//! * [`qos`]: the QoS profile of every topic; [`topics`]: the topic names;
//! * [`node`]: node creation, typed publishers/subscriptions, forwarding into channels;
//! * [`logging`]: stderr + `/rosout`, rate-limited warnings;
//! * [`matched`]: which writers have matched readers (plant_sim skips unread viewer writes);
//! * [`convert`]: messages <-> `formation_core` values, stamps <-> steps, input validation;
//! * [`load`]: configuration files and agent selections with errors naming file/field/agent;
//! * [`record`]: the run figures of `formation_core::sim`, for the plant's CSV and summary;
//! * [`bag`]: MCAP recording (ros2 profile: `ros2msg` schemas, CDR messages as published);
//! * [`plot`]: SVG figures of a run (trajectories, formation errors, positions);
//! * [`machine`]: the nodes' protocols as sans-IO state machines (inputs and a clock in,
//!   actions out), unit-tested with a simulated clock;
//! * [`reason`]: the typed reasons that key every counter; [`counters`]: the counters;
//! * [`diagnostics`]: `/diagnostics` statuses; [`summary`]: `summary.json`;
//! * [`latency`]: the real-time loop latency's histogram (constant memory).

//!
//! ## Memory
//!
//! With the `jemalloc` feature (the default) every binary linking this crate, the three nodes
//! among them, allocates with jemalloc (`tikv-jemallocator`), C's `malloc` included (the zstd
//! contexts of the recorder, OpenSSL). The workspace's `.cargo/config.toml` builds it with
//! `dirty_decay_ms:0,muzzy_decay_ms:0`: a freed page goes back to the kernel at once. Measured
//! with scripts/soak.sh (N = 20, 600 s, README "Soak"): with glibc's malloc plant_sim's resident
//! memory grew by 1-10 % over ten minutes (glibc's thread arenas kept the 3.5 MB zstd context
//! of each new recording file and fragmented around it), with this allocator every process
//! stayed within +-0.7 %. `MALLOC_CONF` at run time overrides the settings;
//! `--no-default-features` keeps the system allocator.

#![deny(missing_docs)]

/// The allocator of every binary linking this crate (module documentation, "Memory").
#[cfg(feature = "jemalloc")]
#[global_allocator]
static GLOBAL: tikv_jemallocator::Jemalloc = tikv_jemallocator::Jemalloc;

pub mod bag;
pub mod context;
pub mod convert;
pub mod counters;
pub mod diagnostics;
pub mod error;
pub mod latency;
pub mod load;
pub mod logging;
pub mod machine;
pub mod matched;
pub mod node;
pub mod param_services;
pub mod params;
pub mod plot;
pub mod qos;
pub mod reason;
pub mod record;
pub mod ros_args;
pub mod sched;
pub mod settings;
pub mod summary;
pub mod topics;

pub use error::{Error, Result};

/// Runs `f` on a single-threaded tokio runtime and exits the process with its verdict: 0, or
/// the error printed as `<program>: error: ...` and [`Error::exit_code`].
///
/// The runtime has tokio's timers and no I/O driver: nothing in the nodes does I/O through
/// tokio (DDS runs on RustDDS's own threads; signals come through [`shutdown_signal`]'s
/// thread). That matters for the hand-over of every received sample: RustDDS's thread wakes
/// the reader's task, and with an I/O driver each such wake from another thread writes the
/// driver's eventfd, one system call per sample (plant_sim receives 100 commands a step at
/// N = 100), whether or not the runtime was already awake. Without one, a wake is an atomic
/// swap, plus one futex wake when the runtime's thread was parked.
pub fn main_with<F, Fut>(program: &str, f: F) -> !
where
    F: FnOnce() -> Fut,
    Fut: std::future::Future<Output = Result<()>>,
{
    let rt = match tokio::runtime::Builder::new_current_thread()
        .enable_time()
        .build()
    {
        Ok(rt) => rt,
        Err(e) => {
            eprintln!("{program}: error: cannot start the async runtime: {e}");
            std::process::exit(1);
        }
    };
    let code = match rt.block_on(f()) {
        Ok(()) => 0,
        Err(e) => {
            eprintln!("{program}: error: {e}");
            e.exit_code()
        }
    };
    // the DDS participant's threads are joined when the context drops; leave promptly
    drop(rt);
    std::process::exit(code)
}

/// Completes on the first SIGINT or SIGTERM after this call.
///
/// The handlers are installed now, not when the future is first polled, so a signal between
/// the two is not lost; from then on neither signal terminates the process by itself. A thread
/// of its own waits for them (signal-hook's self-pipe) and wakes the task awaiting the future,
/// since [`main_with`]'s runtime has no I/O driver for tokio's signal handling. If the handlers
/// or the thread cannot be set up, the future never completes.
pub fn shutdown_signal() -> impl std::future::Future<Output = ()> {
    use signal_hook::consts::{SIGINT, SIGTERM};
    let (tx, rx) = tokio::sync::oneshot::channel::<()>();
    let waiting = signal_hook::iterator::Signals::new([SIGINT, SIGTERM])
        .ok()
        .and_then(|mut signals| {
            std::thread::Builder::new()
                .name("signals".into())
                .spawn(move || {
                    if signals.forever().next().is_some() {
                        let _ = tx.send(());
                    }
                })
                .ok()
        })
        .is_some();
    async move {
        if !waiting || rx.await.is_err() {
            std::future::pending::<()>().await
        }
    }
}
