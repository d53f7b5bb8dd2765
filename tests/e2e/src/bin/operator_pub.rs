//! `operator_pub SECONDS FX FY TAUZ`: an operator publishing `(f^F, tau^F)` on
//! `/formation/pilot/cmd` (geometry_msgs/msg/Accel) every 50 ms for SECONDS, with the pilot's
//! operator QoS. The e2e tests run it inside the private network namespace only.

use std::time::{Duration, Instant};

use formation_msgs::{Accel, Vector3};
use formation_ros::context::{create_context, DdsEnv};
use formation_ros::{qos, topics};
use ros2_client::{MessageTypeName, Name, NodeName, NodeOptions};

fn main() {
    let a: Vec<f64> = std::env::args()
        .skip(1)
        .map(|s| s.parse().expect("numbers: SECONDS FX FY TAUZ"))
        .collect();
    let (secs, fx, fy, tz) = (a[0], a[1], a[2], a[3]);
    let env = DdsEnv::from_env().expect("environment");
    let ctx = create_context(&env).expect("context");
    let mut node = ctx
        .new_node(
            NodeName::new("/", "operator").unwrap(),
            NodeOptions::new().start_parameter_services(false),
        )
        .expect("node");
    let (ns, base) = topics::split(topics::PILOT_CMD);
    let topic = node
        .create_topic(
            &Name::new(&ns, &base).unwrap(),
            MessageTypeName::new("geometry_msgs", "Accel"),
            &qos::OPERATOR,
        )
        .expect("topic");
    let p = node
        .create_publisher::<Accel>(&topic, Some(qos::OPERATOR))
        .expect("publisher");
    let t0 = Instant::now();
    let mut n = 0;
    while t0.elapsed().as_secs_f64() < secs {
        let _ = p.publish(Accel::new(
            Vector3::new(fx, fy, 0.0),
            Vector3::new(0.0, 0.0, tz),
        ));
        n += 1;
        std::thread::sleep(Duration::from_millis(50));
    }
    println!("operator_pub: published {n} commands");
}
