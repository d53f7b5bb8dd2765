//! `steering_pub SECONDS`: a writer on `/formation/steering` that is not the pilot, publishing a
//! hold command (`formation_msgs/msg/SteeringCommand`, zero accelerations) every 10 ms for
//! SECONDS with the commands' real-time QoS. It needs nothing from anyone (unlike a second
//! pilot_node, which publishes only once it gets steering points), so it is the intruder of
//! tests/security. DDS settings and DDS Security from the environment (`ROS_SECURITY_*`).
//! Prints `steering_pub: published N commands`; exits 1 when its writer cannot be created.
//! The tests run it inside the private network namespace only.

use std::time::{Duration, Instant};

use formation_msgs::{Header, Quaternion, SteeringCommand, Time, Vector3};
use formation_ros::context::{create_context, DdsEnv};
use formation_ros::{qos, topics};
use ros2_client::{MessageTypeName, Name, NodeName, NodeOptions};

fn main() {
    let secs: f64 = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .expect("steering_pub SECONDS");
    let env = DdsEnv::from_env().expect("environment");
    eprintln!("steering_pub: {}", env.describe());
    let ctx = create_context(&env).expect("context");
    let mut node = ctx
        .new_node(
            NodeName::new("/", "steering_pub").unwrap(),
            NodeOptions::new().start_parameter_services(false),
        )
        .expect("node");
    let q = qos::data(true, false);
    let (ns, base) = topics::split(&topics::resolve("/", topics::STEERING));
    let topic = node
        .create_topic(
            &Name::new(&ns, &base).unwrap(),
            MessageTypeName::new("formation_msgs", "SteeringCommand"),
            &q,
        )
        .expect("topic");
    let p = match node.create_publisher::<SteeringCommand>(&topic, Some(q)) {
        Ok(p) => p,
        Err(e) => {
            eprintln!("steering_pub: cannot create the steering writer: {e}");
            std::process::exit(1);
        }
    };
    let t0 = Instant::now();
    let mut n = 0u32;
    while t0.elapsed().as_secs_f64() < secs {
        let stamp = Time {
            sec: (n / 100) as i32,
            nanosec: (n % 100) * 10_000_000,
        };
        let zero = Vector3::new(0.0, 0.0, 0.0);
        if p.publish(SteeringCommand {
            header: Header::new(stamp, formation_msgs::WORLD_FRAME),
            linear_acceleration: zero,
            angular_acceleration: zero,
            orientation: Quaternion::IDENTITY,
            angular_velocity: zero,
        })
        .is_ok()
        {
            n += 1;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    println!("steering_pub: published {n} commands");
}
