//! The notes a log carries about the run that wrote it.

/// Kind of the log note that carries the planner configuration (TOML).
pub const PLANNER_CONFIG_NOTE: &str = "planner_config";
