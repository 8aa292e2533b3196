//! `hitter mocap check --natnet HOST[:PORT] [--multicast ADDR] [--seconds S] --json`: connect,
//! count frames for a while, report what streams.

use std::net::{Ipv4Addr, SocketAddr, SocketAddrV4, ToSocketAddrs};
use std::time::{Duration, Instant};

use serde::Serialize;

use crate::ball::{BallPicker, BallPickerConfig};
use crate::calibration::Calibration;
use crate::client::{ClientSettings, NatNetClient, DEFAULT_COMMAND_PORT};
use crate::error::Error;

/// How long the first frame may take.
const FIRST_FRAME: Duration = Duration::from_secs(1);

/// Settings of [`check`].
#[derive(Debug, Clone, PartialEq)]
pub struct CheckSettings {
    /// `HOST[:PORT]`, PORT the command port (default 1510).
    pub server: String,
    /// The multicast group; `None` for unicast.
    pub multicast: Option<Ipv4Addr>,
    /// How long to count frames after the first, s.
    pub seconds: f64,
    /// Mocap to table, for the ball picker's play volume.
    pub calibration: Calibration,
    /// The ball picker.
    pub picker: BallPickerConfig,
}

impl CheckSettings {
    /// Unicast to `server` for 2 s, Motive's default y-up frame.
    #[must_use]
    pub fn new(server: impl Into<String>) -> Self {
        Self {
            server: server.into(),
            multicast: None,
            seconds: 2.0,
            calibration: Calibration::default(),
            picker: BallPickerConfig::default(),
        }
    }
}

/// What [`check`] saw (the `--json` output).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CheckReport {
    /// Frames received.
    pub frames: u64,
    /// Frame rate on the capture clock, Hz (0 with fewer than two frames).
    pub rate_hz: f64,
    /// The rigid bodies the model definitions name, by id.
    pub rigid_bodies: Vec<String>,
    /// Median number of unlabeled markers per frame.
    pub unlabeled_markers_median: f64,
    /// Frames where the ball picker found a ball.
    pub ball_frames: u64,
}

/// Resolves `HOST[:PORT]` (default port 1510) to an IPv4 address.
/// # Errors
/// [`Error::Setting`] for an unparsable or unresolvable address, or one without IPv4.
pub fn parse_server(server: &str) -> Result<SocketAddrV4, Error> {
    let with_port = if server
        .rsplit_once(':')
        .is_some_and(|(_, p)| p.parse::<u16>().is_ok())
    {
        server.to_string()
    } else {
        format!("{server}:{DEFAULT_COMMAND_PORT}")
    };
    let addresses = with_port
        .to_socket_addrs()
        .map_err(|e| Error::Setting(format!("cannot resolve NatNet server {server:?}: {e}")))?;
    addresses
        .filter_map(|a| match a {
            SocketAddr::V4(v4) => Some(v4),
            SocketAddr::V6(_) => None,
        })
        .next()
        .ok_or_else(|| Error::Setting(format!("NatNet server {server:?} has no IPv4 address")))
}

/// Connects to the server, waits up to 1 s for a first frame, then counts frames for
/// `seconds`.
/// # Errors
/// "no NatNet frames from HOST:PORT within 1 s" ([`Error::NoFrames`], or
/// [`Error::NoServerInfo`] when not even NAT_CONNECT is answered), and the errors of
/// [`NatNetClient::connect`].
pub fn check(settings: &CheckSettings) -> Result<CheckReport, Error> {
    let bad_seconds =
        || Error::Setting(format!("--seconds {} is not a duration", settings.seconds));
    let seconds = Duration::try_from_secs_f64(settings.seconds).map_err(|_| bad_seconds())?;
    // Checked before connecting, so that a bad setting never waits for a server.
    Instant::now()
        .checked_add(seconds)
        .ok_or_else(bad_seconds)?;
    let server = parse_server(&settings.server)?;
    let client_settings = match settings.multicast {
        Some(group) => ClientSettings::multicast(server, group),
        None => ClientSettings::unicast(server),
    };
    let mut client = NatNetClient::connect(&client_settings)?;
    let mut tally = Tally::new(settings);
    let Some(first) = client.receive(FIRST_FRAME)? else {
        return Err(Error::NoFrames {
            server: server.to_string(),
        });
    };
    tally.add(&first);
    let end = Instant::now()
        .checked_add(seconds)
        .ok_or_else(bad_seconds)?;
    while let Some(wait) = end
        .checked_duration_since(Instant::now())
        .filter(|d| !d.is_zero())
    {
        if let Some(frame) = client.receive(wait)? {
            tally.add(&frame);
        }
    }
    let rigid_bodies = client
        .rigid_bodies()
        .into_iter()
        .map(|(_, n)| n.to_string())
        .collect();
    Ok(tally.report(rigid_bodies))
}

/// The running counts of a check.
struct Tally {
    calibration: Calibration,
    picker: BallPicker,
    frames: u64,
    first_t: f64,
    last_t: f64,
    marker_counts: Vec<usize>,
    markers: Vec<[f64; 3]>,
    ball_frames: u64,
}

impl Tally {
    fn new(settings: &CheckSettings) -> Self {
        Self {
            calibration: settings.calibration,
            picker: BallPicker::new(settings.picker),
            frames: 0,
            first_t: 0.0,
            last_t: 0.0,
            marker_counts: Vec::new(),
            markers: Vec::new(),
            ball_frames: 0,
        }
    }

    fn add(&mut self, frame: &crate::client::NatNetFrame) {
        if self.frames == 0 {
            self.first_t = frame.capture_time_s;
        }
        self.frames += 1;
        self.last_t = frame.capture_time_s;
        self.marker_counts.push(frame.unlabeled_markers.len());
        self.markers.clear();
        let c = self.calibration;
        self.markers
            .extend(frame.unlabeled_markers.iter().map(|m| c.point(*m)));
        self.ball_frames += u64::from(
            self.picker
                .pick(frame.capture_time_s, &self.markers)
                .is_some(),
        );
    }

    fn report(mut self, rigid_bodies: Vec<String>) -> CheckReport {
        let span = self.last_t - self.first_t;
        let rate_hz = if self.frames > 1 && span > 0.0 {
            (self.frames - 1) as f64 / span
        } else {
            0.0
        };
        CheckReport {
            frames: self.frames,
            rate_hz,
            rigid_bodies,
            unlabeled_markers_median: median(&mut self.marker_counts),
            ball_frames: self.ball_frames,
        }
    }
}

fn median(values: &mut [usize]) -> f64 {
    if values.is_empty() {
        return 0.0;
    }
    values.sort_unstable();
    let n = values.len();
    if n % 2 == 1 {
        values[n / 2] as f64
    } else {
        (values[n / 2 - 1] + values[n / 2]) as f64 / 2.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn server_addresses() {
        assert_eq!(parse_server("127.0.0.1").unwrap().port(), 1510);
        assert_eq!(parse_server("127.0.0.1:4000").unwrap().port(), 4000);
        assert_eq!(
            parse_server("localhost:4000").unwrap().ip(),
            &Ipv4Addr::LOCALHOST
        );
        assert!(parse_server("127.0.0.1:99999").is_err());
        assert!(parse_server("").is_err());
    }

    #[test]
    fn bad_durations_are_errors() {
        for seconds in [f64::NAN, -1.0, f64::INFINITY, 1e300] {
            let mut settings = CheckSettings::new("127.0.0.1:9");
            settings.seconds = seconds;
            assert!(
                matches!(check(&settings), Err(Error::Setting(_))),
                "{seconds}"
            );
        }
    }

    #[test]
    fn medians() {
        assert_eq!(median(&mut []), 0.0);
        assert_eq!(median(&mut [3, 1, 2]), 2.0);
        assert_eq!(median(&mut [4, 1, 2, 3]), 2.5);
    }

    #[test]
    fn report_keys() {
        let report = CheckReport {
            frames: 1,
            rate_hz: 0.0,
            rigid_bodies: vec!["pelvis".into()],
            unlabeled_markers_median: 1.0,
            ball_frames: 0,
        };
        let json = serde_json::to_value(&report).unwrap();
        let mut keys: Vec<_> = json.as_object().unwrap().keys().cloned().collect();
        keys.sort();
        assert_eq!(
            keys,
            [
                "ball_frames",
                "frames",
                "rate_hz",
                "rigid_bodies",
                "unlabeled_markers_median"
            ]
        );
    }

    #[test]
    fn nothing_listening_is_a_clear_error() {
        // A bound socket that never answers.
        let silent = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
        let addr = silent.local_addr().unwrap().to_string();
        let mut settings = CheckSettings::new(addr.clone());
        settings.seconds = 0.0;
        let err = check(&settings).unwrap_err().to_string();
        assert!(
            err.starts_with(&format!("no NatNet frames from {addr} within 1 s")),
            "{err}"
        );
    }
}
