//! Topic and frame names (ARCHITECTURE.md, "Topics"). Agents are numbered from 1 in every
//! name. Formation topics are **relative** names, resolved in the node's namespace as rcl does
//! ([`resolve`]): all nodes of a formation live in the formation's namespace, so with the
//! default namespace `/` the resolved names are `/agent_1/cmd_accel` and so on, and
//! `-r __ns:=/team_a` moves a whole formation to `/team_a/agent_1/cmd_accel`. `/clock`, `/tf`,
//! `/rosout` and `/diagnostics` are absolute (global), as in ROS 2. `-r FROM:=TO` renames a
//! topic after that ([`crate::ros_args::RosArgs::remap_topic`]).
//!
//! Frames follow the namespace the same way ([`frame`]): `agent_1` in `/`, `team_a/agent_1` in
//! `/team_a` (tf2 frame ids carry no leading slash); the world frame is shared.

/// `agent_<i>/relative_position/agent_<j>`: delta_ij = p_i - p_j (plant_sim -> agent i).
pub fn relative_position(i: usize, j: usize) -> String {
    format!("agent_{i}/relative_position/agent_{j}")
}

/// `agent_<i>/cmd_accel`: u_i (agent i -> plant_sim).
pub fn cmd_accel(i: usize) -> String {
    format!("agent_{i}/cmd_accel")
}

/// `agent_<i>/odom`: ground truth (plant_sim -> viewers), or a robot's odometry (robot ->
/// agents with `--sensing odometry`).
pub fn odom(i: usize) -> String {
    format!("agent_{i}/odom")
}

/// `agent_<i>/pose`: a robot's pose (`geometry_msgs/msg/PoseStamped`, robot or motion capture
/// -> agents with `--sensing poses`, pilot with `--steering-point poses`).
pub fn pose(i: usize) -> String {
    format!("agent_{i}/pose")
}

/// `agent_<i>/cmd_vel`: a velocity command (`geometry_msgs/msg/Twist`, body frame; agent i with
/// `--output velocity | unicycle` -> a robot).
pub fn cmd_vel(i: usize) -> String {
    format!("agent_{i}/cmd_vel")
}

/// The pilot's broadcast (pilot -> every agent).
pub const STEERING: &str = "formation/steering";
/// p^s, v^s (plant_sim -> pilot).
pub const STEERING_POINT: &str = "formation/steering_point";
/// RViz markers (plant_sim -> viewers).
pub const MARKERS: &str = "formation/markers";
/// Operator commands (f^F, tau^F) for an operator pilot.
pub const PILOT_CMD: &str = "formation/pilot/cmd";
/// Simulated time (global).
pub const CLOCK: &str = "/clock";
/// The TF tree (global; `tf2_msgs/msg/TFMessage`).
pub const TF: &str = "/tf";
/// Every node's health (`diagnostic_msgs/msg/DiagnosticArray`, 1 Hz of wall time; global).
pub const DIAGNOSTICS: &str = "/diagnostics";

/// The shared inertial frame (not namespaced).
pub const WORLD_FRAME: &str = formation_msgs::WORLD_FRAME;

/// Node name of agent i (`agent_<i>`), the same in every namespace.
pub fn agent_node_name(i: usize) -> String {
    format!("agent_{i}")
}

/// `name` resolved in `namespace` as rcl resolves a topic name: absolute names (`/x`) stay,
/// relative names are prefixed with the namespace (`/` + name in the root namespace).
pub fn resolve(namespace: &str, name: &str) -> String {
    if name.starts_with('/') {
        name.to_string()
    } else if namespace == "/" || namespace.is_empty() {
        format!("/{name}")
    } else {
        format!("{}/{name}", namespace.trim_end_matches('/'))
    }
}

/// Frame id of `name` (`agent_1`, `formation`) in `namespace`: `team_a/agent_1` in `/team_a`,
/// `agent_1` in `/` (frame ids have no leading slash).
pub fn frame(namespace: &str, name: &str) -> String {
    let ns = namespace.trim_matches('/');
    if ns.is_empty() {
        name.to_string()
    } else {
        format!("{ns}/{name}")
    }
}

/// Frame of agent i in `namespace` ([`frame`]).
pub fn agent_frame(namespace: &str, i: usize) -> String {
    frame(namespace, &agent_node_name(i))
}

/// Frame of the virtual structure (the steering point with q^F) in `namespace` ([`frame`]).
pub fn formation_frame(namespace: &str) -> String {
    frame(namespace, "formation")
}

/// Splits a topic name into ros2-client's `(namespace, base)`; a relative name is taken in the
/// root namespace (resolve it first with [`resolve`] for another namespace).
pub fn split(topic: &str) -> (String, String) {
    let absolute = resolve("/", topic);
    match absolute.rsplit_once('/') {
        Some(("", base)) => ("/".to_string(), base.to_string()),
        Some((ns, base)) => (ns.to_string(), base.to_string()),
        None => ("/".to_string(), absolute),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names() {
        assert_eq!(relative_position(1, 2), "agent_1/relative_position/agent_2");
        assert_eq!(cmd_accel(4), "agent_4/cmd_accel");
        assert_eq!(split("/clock"), ("/".into(), "clock".into()));
        assert_eq!(
            split(&resolve("/", &relative_position(1, 2))),
            ("/agent_1/relative_position".into(), "agent_2".into())
        );
    }

    #[test]
    fn relative_names_move_with_the_namespace_and_global_ones_do_not() {
        assert_eq!(resolve("/", &cmd_accel(1)), "/agent_1/cmd_accel");
        assert_eq!(
            resolve("/team_a", &cmd_accel(1)),
            "/team_a/agent_1/cmd_accel"
        );
        assert_eq!(
            resolve("/lab/team_a", STEERING),
            "/lab/team_a/formation/steering"
        );
        assert_eq!(resolve("/team_a/", STEERING), "/team_a/formation/steering");
        for global in [CLOCK, TF, DIAGNOSTICS] {
            assert_eq!(resolve("/team_a", global), global);
        }
    }

    #[test]
    fn frames_carry_the_namespace_without_a_leading_slash() {
        assert_eq!(agent_frame("/", 3), "agent_3");
        assert_eq!(agent_frame("/team_a", 3), "team_a/agent_3");
        assert_eq!(formation_frame("/lab/team_a"), "lab/team_a/formation");
        assert_eq!(formation_frame("/"), "formation");
    }
}
