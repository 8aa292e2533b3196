//! Typed errors of the crate.

use std::io;

/// A failure of the NatNet client, server, source or check.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A socket operation failed.
    #[error("{context}: {source}")]
    Io {
        /// What was being done.
        context: String,
        /// The operating-system error.
        #[source]
        source: io::Error,
    },
    /// A datagram could not be decoded.
    #[error("invalid NatNet datagram: {0}")]
    Decode(#[source] natnet::Error),
    /// A message could not be encoded.
    #[error("cannot encode NatNet message: {0}")]
    Encode(#[source] natnet::Error),
    /// The server speaks a NatNet version whose layout is not supported.
    #[error(
        "NatNet server {server} speaks protocol {version}; supported: {}",
        crate::SUPPORTED_VERSIONS
    )]
    UnsupportedVersion {
        /// The server address.
        server: String,
        /// The protocol version it reported.
        version: String,
    },
    /// The server did not answer NAT_CONNECT in time.
    #[error("no NatNet frames from {server} within 1 s (no reply to NAT_CONNECT within {timeout_ms} ms)")]
    NoServerInfo {
        /// The server address.
        server: String,
        /// The handshake timeout.
        timeout_ms: u64,
    },
    /// The server did not answer NAT_REQUEST_MODELDEF in time.
    #[error("no MODELDEF reply from {server} within {timeout_ms} ms")]
    NoModelDef {
        /// The server address.
        server: String,
        /// The timeout.
        timeout_ms: u64,
    },
    /// The server answered but no frame arrived.
    #[error("no NatNet frames from {server} within 1 s")]
    NoFrames {
        /// The server address.
        server: String,
    },
    /// A `HOST[:PORT]` or other setting was not usable.
    #[error("invalid setting: {0}")]
    Setting(String),
    /// A calibration could not be read or fitted.
    #[error(transparent)]
    Calibration(#[from] CalibrationError),
}

impl Error {
    /// Wraps an I/O error with what was being done.
    pub(crate) fn io(context: impl Into<String>, source: io::Error) -> Self {
        Self::Io {
            context: context.into(),
            source,
        }
    }
}

/// A calibration file or fit that is not usable.
#[derive(Debug, thiserror::Error)]
pub enum CalibrationError {
    /// The file could not be read.
    #[error("cannot read calibration {path}: {source}")]
    Read {
        /// The path.
        path: String,
        /// The operating-system error.
        #[source]
        source: io::Error,
    },
    /// The TOML is malformed or has unknown keys.
    #[error("invalid calibration TOML: {0}")]
    Toml(#[from] toml::de::Error),
    /// A value is NaN or infinite.
    #[error("calibration `{field}` has a non-finite value")]
    NonFinite {
        /// The key.
        field: &'static str,
    },
    /// The rotation quaternion is not of unit norm.
    #[error("calibration rotation_wxyz has norm {norm}, not 1 (±1e-3)")]
    NotUnit {
        /// Its norm.
        norm: f64,
    },
    /// Neither or both of `rotation_wxyz` and `up_axis` were given.
    #[error("calibration needs exactly one of `rotation_wxyz` and `up_axis`")]
    RotationChoice,
    /// Point lists of different lengths, too few points or non-finite points.
    #[error("calibration fit: {0}")]
    BadPoints(String),
    /// The points are (nearly) collinear, or do not correspond (two corners of a rectangle
    /// swapped give the same rank-deficient cross-covariance): the rotation is undetermined.
    #[error("calibration fit: the points are collinear, or their order does not match (two corners swapped?)")]
    Degenerate,
}
