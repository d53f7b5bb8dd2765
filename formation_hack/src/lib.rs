//! The workspace's one feature set (a "workspace-hack" crate, generated and kept by
//! [`cargo hakari`](https://docs.rs/cargo-hakari)): every member depends on it, and it depends
//! on each shared dependency with the union of the features any member's build asks for
//! (tests and dev-dependencies included). So `cargo build -p agent_node -p pilot_node -p
//! plant_sim`, a colcon build of one package and `cargo test --workspace` resolve the same
//! features and share one set of artifacts in `target/`, instead of rebuilding every crate
//! under the nodes for each selection of packages (6 min each on the 2-core CI machine), and
//! the binaries a user builds are the ones the tests ran.
//!
//! After changing a dependency anywhere in the workspace: `cargo hakari generate` (and
//! `cargo hakari manage-deps` for a new member); `cargo hakari verify` checks it.
//! No code lives here.
