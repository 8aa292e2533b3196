//! Errors of the DDS side.

/// Result of this crate.
pub type Result<T, E = DdsError> = std::result::Result<T, E>;

/// Why talking to the robot failed.
#[derive(Debug, thiserror::Error)]
pub enum DdsError {
    /// The network interface cannot carry DDS.
    #[error("network interface {name}: {why}")]
    Interface { name: String, why: String },
    /// A domain id DDS cannot map to ports.
    #[error("DDS domain {0} is out of range (0..=232)")]
    Domain(u16),
    /// rustdds refused.
    #[error("DDS: {0}")]
    Dds(String),
    /// No robot answered.
    #[error("no rt/lowstate on domain {domain} via {interface} within {seconds} s (is the robot on, on this network, and the domain right?)")]
    NoState {
        domain: u16,
        interface: String,
        seconds: f64,
    },
    /// The robot went silent while we commanded it.
    #[error("rt/lowstate silent for {silent_ms:.0} ms (limit {limit_ms:.0} ms): stopped sending commands")]
    StateSilent { silent_ms: f64, limit_ms: f64 },
    /// Bad settings.
    #[error("{0}")]
    Settings(String),
    /// The process bus.
    #[error(transparent)]
    Runtime(#[from] runtime::RuntimeError),
    /// The process bus.
    #[error(transparent)]
    Bus(#[from] mocap_io::TransportError),
}
