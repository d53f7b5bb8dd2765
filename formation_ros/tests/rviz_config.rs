//! `config/formation.rviz`, the saved RViz 2 view: its fixed frame is the world frame the
//! nodes publish in, it shows the TF tree plant_sim broadcasts, and every topic it subscribes
//! to is one plant_sim publishes (resolved in the root namespace), with a QoS that matches
//! the one offered (formation_ros::qos::VIEWER). No RViz is installable here, so this is what
//! can be checked of the file without it.

use formation_ros::topics;
use serde_yaml::Value;

fn view() -> Value {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../config/formation.rviz");
    let text = std::fs::read_to_string(path).expect("config/formation.rviz");
    serde_yaml::from_str(&text).expect("config/formation.rviz is YAML")
}

#[test]
fn the_saved_view_shows_what_the_nodes_publish() {
    let v = view();
    let manager = &v["Visualization Manager"];
    assert_eq!(
        manager["Global Options"]["Fixed Frame"].as_str(),
        Some(topics::WORLD_FRAME)
    );
    let displays = manager["Displays"].as_sequence().expect("Displays");
    let class = |d: &Value| d["Class"].as_str().unwrap_or_default().to_string();
    assert!(
        displays
            .iter()
            .any(|d| class(d) == "rviz_default_plugins/TF" && d["Enabled"] == Value::Bool(true)),
        "a TF display"
    );
    let mut topics_shown: Vec<(String, String)> = displays
        .iter()
        .filter_map(|d| {
            let t = &d["Topic"];
            t["Value"].as_str().map(|name| {
                // a reliable reader needs a reliable writer, transient local a transient one:
                // plant_sim's viewer topics are reliable and volatile
                assert_eq!(t["Reliability Policy"].as_str(), Some("Reliable"), "{name}");
                assert_eq!(t["Durability Policy"].as_str(), Some("Volatile"), "{name}");
                (class(d), name.to_string())
            })
        })
        .collect();
    topics_shown.sort();
    let mut want = vec![(
        "rviz_default_plugins/MarkerArray".to_string(),
        topics::resolve("/", topics::MARKERS),
    )];
    for i in 1..=4 {
        want.push((
            "rviz_default_plugins/Odometry".to_string(),
            topics::resolve("/", &topics::odom(i)),
        ));
    }
    want.sort();
    assert_eq!(topics_shown, want);
}
