//! The notes a log carries about the run that wrote it.

/// Kind of the log note that carries the planner configuration (TOML).
pub const PLANNER_CONFIG_NOTE: &str = "planner_config";

/// Kind of the log note that carries a simulated session's world (the TOML
/// of `hitter sim --world`, every key written out), so a log says which
/// world its mocap frames came from.
pub const SIM_WORLD_NOTE: &str = "sim_world";
