//! A NatNet 3.0–4.1 client, unicast or multicast.
//!
//! # How data reaches the client
//!
//! - **Unicast** (Motive's "Transmission Type: Unicast"): the client binds one UDP socket
//!   (the command socket, an ephemeral port) and sends NAT_CONNECT from it to the server's
//!   command port (Motive default 1510). The server answers SERVERINFO and from then on
//!   sends every FrameOfData, from its data port (1511), to the address NAT_CONNECT came
//!   from: the command socket. This is what NaturalPoint's `NatNetClient.py` relies on (its
//!   unicast data socket is bound to port 0 and never announced; frames are processed by
//!   its command-socket thread). The client keeps the stream alive with NAT_KEEPALIVE
//!   on the command socket, once per [`ClientSettings::keepalive_interval`] (the SDK sample
//!   sends one after each datagram it receives; once a second is our choice).
//! - **Multicast**: frames go to a group (Motive default 239.255.42.99) on the data port
//!   the SERVERINFO reply advertises (1511); the client binds `0.0.0.0:data_port` and joins
//!   the group on [`ClientSettings::interface`], with `SO_REUSEADDR` so that other NatNet
//!   clients on the host share the port. Commands still use the command socket; no
//!   keep-alives.
//!
//! In unicast, only datagrams from the server's IP address are accepted; in multicast any
//! source is (Motive may send from another interface than the one answering commands).

use std::collections::HashMap;
use std::io;
use std::net::{Ipv4Addr, SocketAddr, SocketAddrV4, UdpSocket};
use std::sync::Arc;
use std::time::{Duration, Instant};

use natnet::{
    command, Decoder, FrameOfData, Message, MessageHeader, ModelDef, ParsePolicy, ServerInfo,
    Version, NAT_FRAMEOFDATA, NAT_MODELDEF, NAT_SERVERINFO,
};

use crate::error::Error;

/// Motive's default command port; the data port is the next one.
pub const DEFAULT_COMMAND_PORT: u16 = 1510;
/// Motive's default multicast group.
pub const DEFAULT_MULTICAST_GROUP: Ipv4Addr = Ipv4Addr::new(239, 255, 42, 99);

/// Largest IPv4 UDP payload: the receive buffer, so no datagram is truncated.
const MAX_DATAGRAM: usize = 65_507;
/// How often a request is resent while waiting for its reply (UDP may lose it).
const RESEND_INTERVAL: Duration = Duration::from_millis(250);
/// Labeled-marker params bit 0: occluded, the position is stale (NatNet SDK SampleClient).
const MARKER_OCCLUDED: u16 = 0x01;
/// Labeled-marker params bit 4: unlabeled (point-cloud) marker.
const MARKER_UNLABELED: u16 = 0x10;
/// Frame params bit 1: the model list changed (re-read the definitions).
const FRAME_MODELS_CHANGED: u16 = 0x02;
/// At most one model re-request per this interval, however many frames carry the flag.
const MODEL_REQUEST_INTERVAL: Duration = Duration::from_secs(1);

/// How to reach a server.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ClientSettings {
    /// The server's command address (`HOST:1510` for Motive).
    pub server: SocketAddrV4,
    /// The multicast group to join; `None` for unicast.
    pub multicast: Option<Ipv4Addr>,
    /// The local interface to bind (unicast) and to join the group on (multicast);
    /// unspecified lets the operating system choose.
    pub interface: Ipv4Addr,
    /// How long each of NAT_CONNECT and NAT_REQUEST_MODELDEF may take.
    pub handshake_timeout: Duration,
    /// Interval of NAT_KEEPALIVE in unicast.
    pub keepalive_interval: Duration,
}

impl ClientSettings {
    /// Unicast to `server` with 1 s timeouts.
    #[must_use]
    pub fn unicast(server: SocketAddrV4) -> Self {
        Self {
            server,
            multicast: None,
            interface: Ipv4Addr::UNSPECIFIED,
            handshake_timeout: Duration::from_secs(1),
            keepalive_interval: Duration::from_secs(1),
        }
    }

    /// Multicast from `server` on `group`.
    #[must_use]
    pub fn multicast(server: SocketAddrV4, group: Ipv4Addr) -> Self {
        Self {
            multicast: Some(group),
            ..Self::unicast(server)
        }
    }
}

/// One rigid body of a frame, in the server's frame.
#[derive(Debug, Clone, PartialEq)]
pub struct RigidBodyPose {
    /// Streaming id.
    pub id: i32,
    /// Name from the model definitions; `None` for an id they do not list.
    pub name: Option<Arc<str>>,
    /// Position, m.
    pub position: [f64; 3],
    /// Orientation quaternion `[w, x, y, z]` (NatNet sends x, y, z, w).
    pub orientation_wxyz: [f64; 4],
    /// The tracker reported a valid pose (params bit 0).
    pub tracking_valid: bool,
    /// Mean marker error, m.
    pub mean_marker_error_m: f64,
}

/// One decoded FrameOfData.
#[derive(Debug, Clone, PartialEq)]
pub struct NatNetFrame {
    /// The server's frame number.
    pub frame_number: i32,
    /// Capture time on the mocap's own clock, s: the camera mid-exposure tick divided by
    /// the SERVERINFO clock frequency (NatNet 3+). When a server sends no tick (0) or no
    /// frequency, the software `timestamp` instead.
    pub capture_time_s: f64,
    /// The software timestamp of the frame, s (FrameTiming `timestamp`).
    pub timestamp_s: f64,
    /// Time from mid-exposure to transmission on the server, s ((transmit − mid-exposure)
    /// ticks / frequency); `None` without ticks or when transmit precedes mid-exposure.
    pub server_latency_s: Option<f64>,
    /// The transmit time on the server's clock, s; `None` without ticks.
    pub transmit_time_s: Option<f64>,
    /// Unlabeled markers, in the server's frame, m: labeled markers of model 0 (high 16
    /// bits of the id) or flagged unlabeled, not occluded; when there are none, the legacy
    /// "other markers" (servers that send those instead). Never both, so a server sending
    /// both is not counted twice.
    pub unlabeled_markers: Vec<[f64; 3]>,
    /// The rigid bodies.
    pub rigid_bodies: Vec<RigidBodyPose>,
    /// Frame params bits (bit 1: model list changed).
    pub params: u16,
    /// When this process received the datagram.
    pub received: Instant,
}

impl NatNetFrame {
    /// The rigid body named `name`.
    #[must_use]
    pub fn rigid_body(&self, name: &str) -> Option<&RigidBodyPose> {
        self.rigid_bodies
            .iter()
            .find(|b| b.name.as_deref() == Some(name))
    }
}

/// What the client skipped.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ClientStats {
    /// Frames returned.
    pub frames: u64,
    /// Datagrams that failed to decode.
    pub decode_errors: u64,
    /// Datagrams from another address than the server's (unicast).
    pub foreign: u64,
    /// Other messages (message strings, replies) ignored.
    pub other: u64,
    /// Model definitions received after the handshake.
    pub model_updates: u64,
}

/// Decodes a FrameOfData datagram of protocol `version` with a `clock_hz` tick clock
/// (compatible parsing: extensions a newer Motive adds inside sized sections are kept
/// opaque rather than refused). Names are left `None`.
/// # Errors
/// [`Error::Decode`] for anything that is not a well-formed frame of that version,
/// [`Error::UnsupportedVersion`] for an unsupported version.
pub fn decode_frame(
    datagram: &[u8],
    version: Version,
    clock_hz: u64,
) -> Result<NatNetFrame, Error> {
    let decoder = decoder(version, "decode_frame")?;
    match decoder
        .parse(datagram)
        .map_err(Error::Decode)?
        .into_message()
    {
        Message::FrameOfData(frame) => Ok(convert(&frame, clock_hz, Instant::now())),
        _ => Err(Error::Decode(natnet::Error::UnexpectedMessageId {
            found: MessageHeader::parse(datagram).map_or(0, |h| h.message_id),
            expected: NAT_FRAMEOFDATA,
        })),
    }
}

fn decoder(version: Version, server: &str) -> Result<Decoder, Error> {
    Decoder::new(version)
        .map(|d| d.with_policy(ParsePolicy::Compatible))
        .map_err(|_| Error::UnsupportedVersion {
            server: server.to_string(),
            version: version.to_string(),
        })
}

fn convert(frame: &FrameOfData, clock_hz: u64, received: Instant) -> NatNetFrame {
    let timing = frame.timing;
    let seconds = |ticks: u64| (clock_hz > 0 && ticks > 0).then(|| ticks as f64 / clock_hz as f64);
    let mid = seconds(timing.camera_mid_exposure);
    let transmit = seconds(timing.transmit);
    let server_latency_s = match (mid, transmit) {
        (Some(m), Some(t)) if timing.transmit >= timing.camera_mid_exposure => Some(t - m),
        _ => None,
    };
    NatNetFrame {
        frame_number: frame.frame_number,
        capture_time_s: mid.unwrap_or(timing.timestamp),
        timestamp_s: timing.timestamp,
        server_latency_s,
        transmit_time_s: transmit,
        unlabeled_markers: unlabeled(frame),
        rigid_bodies: frame.rigid_bodies.iter().map(pose).collect(),
        params: frame.params,
        received,
    }
}

fn unlabeled(frame: &FrameOfData) -> Vec<[f64; 3]> {
    let labeled: Vec<[f64; 3]> = frame
        .labeled_markers
        .iter()
        .filter(|m| {
            (m.id >> 16 == 0 || m.params & MARKER_UNLABELED != 0) && m.params & MARKER_OCCLUDED == 0
        })
        .map(|m| m.position.map(f64::from))
        .collect();
    if labeled.is_empty() {
        frame
            .other_markers
            .iter()
            .map(|m| m.map(f64::from))
            .collect()
    } else {
        labeled
    }
}

fn pose(body: &natnet::RigidBody) -> RigidBodyPose {
    let [x, y, z, w] = body.orientation.map(f64::from);
    RigidBodyPose {
        id: body.id,
        name: None,
        position: body.position.map(f64::from),
        orientation_wxyz: [w, x, y, z],
        tracking_valid: body.tracking_valid(),
        mean_marker_error_m: f64::from(body.mean_marker_error),
    }
}

/// A connected NatNet client; see the [module docs](self) for the transport.
#[derive(Debug)]
pub struct NatNetClient {
    settings: ClientSettings,
    command: UdpSocket,
    data: Option<UdpSocket>,
    info: ServerInfo,
    decoder: Decoder,
    names: HashMap<i32, Arc<str>>,
    buffer: Box<[u8]>,
    last_keepalive: Instant,
    last_model_request: Option<Instant>,
    stats: ClientStats,
    last_error: Option<String>,
}

impl NatNetClient {
    /// Connects: NAT_CONNECT (SERVERINFO), the version check, the multicast join, then
    /// NAT_REQUEST_MODELDEF for the rigid-body names.
    /// # Errors
    /// [`Error::NoServerInfo`] / [`Error::NoModelDef`] on timeouts,
    /// [`Error::UnsupportedVersion`] for a protocol other than 3.0–4.1, [`Error::Io`] and
    /// [`Error::Decode`] otherwise.
    pub fn connect(settings: &ClientSettings) -> Result<Self, Error> {
        let command = UdpSocket::bind(SocketAddrV4::new(settings.interface, 0))
            .map_err(|e| Error::io("binding the NatNet command socket", e))?;
        let mut buffer = vec![0u8; MAX_DATAGRAM].into_boxed_slice();
        let info = handshake(&command, settings, &mut buffer)?;
        let decoder = decoder(info.protocol_version, &settings.server.to_string())?;
        let data = match settings.multicast {
            Some(group) => Some(join(settings, group, data_port(settings, &info))?),
            None => None,
        };
        let mut client = Self {
            settings: *settings,
            command,
            data,
            info,
            decoder,
            names: HashMap::new(),
            buffer,
            last_keepalive: Instant::now(),
            last_model_request: None,
            stats: ClientStats::default(),
            last_error: None,
        };
        let model = client.request_model()?;
        client.set_names(&model);
        Ok(client)
    }

    /// The server's SERVERINFO.
    #[must_use]
    pub fn server_info(&self) -> &ServerInfo {
        &self.info
    }

    /// The negotiated protocol version.
    #[must_use]
    pub fn version(&self) -> Version {
        self.decoder.version()
    }

    /// The rigid bodies the model definitions list, `(id, name)`, sorted by id.
    #[must_use]
    pub fn rigid_bodies(&self) -> Vec<(i32, Arc<str>)> {
        let mut bodies: Vec<_> = self.names.iter().map(|(id, n)| (*id, n.clone())).collect();
        bodies.sort_by_key(|(id, _)| *id);
        bodies
    }

    /// The counters.
    #[must_use]
    pub fn stats(&self) -> ClientStats {
        self.stats
    }

    /// The last decode error, for diagnostics.
    #[must_use]
    pub fn last_error(&self) -> Option<&str> {
        self.last_error.as_deref()
    }

    /// Waits up to `timeout` for the next frame. Bad datagrams are counted
    /// ([`ClientStats::decode_errors`]) and skipped, not returned as errors: one hostile
    /// datagram must not stop the stream. `Ok(None)` when none arrived in time.
    /// # Errors
    /// [`Error::Io`] when a socket fails.
    pub fn receive(&mut self, timeout: Duration) -> Result<Option<NatNetFrame>, Error> {
        let deadline = deadline_after(timeout);
        loop {
            self.keepalive_if_due()?;
            self.poll_command_in_multicast()?;
            let now = Instant::now();
            if now >= deadline {
                return Ok(None);
            }
            let wait = (deadline - now)
                .min(self.settings.keepalive_interval)
                .max(Duration::from_millis(1));
            let Some((len, source)) = self.recv_data(wait)? else {
                continue;
            };
            if let Some(frame) = self.handle(len, source) {
                self.stats.frames += 1;
                return Ok(Some(frame));
            }
        }
    }

    /// Re-reads the model definitions (e.g. after Motive's asset list changed; frames
    /// flagged "model list changed" trigger a request automatically).
    /// # Errors
    /// As [`NatNetClient::connect`].
    pub fn refresh_model(&mut self) -> Result<(), Error> {
        let model = self.request_model()?;
        self.set_names(&model);
        Ok(())
    }

    fn recv_data(&mut self, wait: Duration) -> Result<Option<(usize, SocketAddr)>, Error> {
        let socket = self.data.as_ref().unwrap_or(&self.command);
        socket
            .set_read_timeout(Some(wait))
            .map_err(|e| Error::io("setting the receive timeout", e))?;
        match socket.recv_from(&mut self.buffer) {
            Ok(received) => Ok(Some(received)),
            Err(e) if transient(&e) => Ok(None),
            Err(e) => Err(Error::io("receiving NatNet data", e)),
        }
    }

    /// In multicast, replies (a MODELDEF after a model change) come on the command socket.
    fn poll_command_in_multicast(&mut self) -> Result<(), Error> {
        if self.data.is_none() {
            return Ok(());
        }
        self.command
            .set_nonblocking(true)
            .map_err(|e| Error::io("polling the command socket", e))?;
        let result = self.command.recv_from(&mut self.buffer);
        self.command
            .set_nonblocking(false)
            .map_err(|e| Error::io("polling the command socket", e))?;
        match result {
            Ok((len, source)) => {
                let _ = self.handle(len, source);
                Ok(())
            }
            Err(e) if transient(&e) => Ok(()),
            Err(e) => Err(Error::io("polling the command socket", e)),
        }
    }

    /// One datagram: a frame is returned, a MODELDEF updates the names, the rest is
    /// counted.
    fn handle(&mut self, len: usize, source: SocketAddr) -> Option<NatNetFrame> {
        let received = Instant::now();
        if self.data.is_none() && source.ip() != *self.settings.server.ip() {
            self.stats.foreign += 1;
            return None;
        }
        let message = match self.decoder.parse(&self.buffer[..len]) {
            Ok(decoded) => decoded.into_message(),
            Err(e) => {
                self.stats.decode_errors += 1;
                self.last_error = Some(e.to_string());
                return None;
            }
        };
        match message {
            Message::FrameOfData(frame) => Some(self.named(&frame, received)),
            Message::ModelDef(model) => {
                self.stats.model_updates += 1;
                self.set_names(&model);
                None
            }
            _ => {
                self.stats.other += 1;
                None
            }
        }
    }

    fn named(&mut self, frame: &FrameOfData, received: Instant) -> NatNetFrame {
        let mut out = convert(frame, self.info.high_res_clock_frequency, received);
        for body in &mut out.rigid_bodies {
            body.name = self.names.get(&body.id).cloned();
        }
        let due = self
            .last_model_request
            .is_none_or(|at| at.elapsed() >= MODEL_REQUEST_INTERVAL);
        if frame.params & FRAME_MODELS_CHANGED != 0 && due {
            // The reply is handled by `handle` when it arrives; a lost one is retried on
            // a later flagged frame.
            self.last_model_request = Some(Instant::now());
            if let Ok(request) = command::request_modeldef() {
                let _ = self
                    .command
                    .send_to(request.as_bytes(), self.settings.server);
            }
        }
        out
    }

    fn set_names(&mut self, model: &ModelDef) {
        self.names = model
            .rigid_bodies()
            .map(|(name, id)| (id, Arc::from(name)))
            .collect();
    }

    fn keepalive_if_due(&mut self) -> Result<(), Error> {
        if self.settings.multicast.is_some()
            || self.last_keepalive.elapsed() < self.settings.keepalive_interval
        {
            return Ok(());
        }
        self.last_keepalive = Instant::now();
        match self
            .command
            .send_to(&command::keepalive_datagram(), self.settings.server)
        {
            Ok(_) => Ok(()),
            // An unreachable server shows as missing frames, not as a failure here.
            Err(e) if transient(&e) || e.kind() == io::ErrorKind::ConnectionRefused => Ok(()),
            Err(e) => Err(Error::io("sending NAT_KEEPALIVE", e)),
        }
    }

    fn request_model(&mut self) -> Result<ModelDef, Error> {
        let request = command::request_modeldef().map_err(|e| Error::Setting(e.to_string()))?;
        let server = self.settings.server;
        let timeout = self.settings.handshake_timeout;
        let reply = exchange(
            &self.command,
            server,
            request.as_bytes(),
            NAT_MODELDEF,
            timeout,
            &mut self.buffer,
        )?;
        let Some(len) = reply else {
            return Err(Error::NoModelDef {
                server: server.to_string(),
                timeout_ms: millis(timeout),
            });
        };
        match self
            .decoder
            .parse(&self.buffer[..len])
            .map_err(Error::Decode)?
            .into_message()
        {
            Message::ModelDef(model) => Ok(model),
            _ => Err(Error::Decode(natnet::Error::UnexpectedMessageId {
                found: 0,
                expected: NAT_MODELDEF,
            })),
        }
    }
}

impl Drop for NatNetClient {
    /// Tells a unicast server to stop sending (best effort).
    fn drop(&mut self) {
        if self.settings.multicast.is_none() {
            let _ = self
                .command
                .send_to(&command::disconnect_datagram(), self.settings.server);
        }
    }
}

/// `now + timeout`, or a year from now for timeouts the clock cannot represent.
fn deadline_after(timeout: Duration) -> Instant {
    let now = Instant::now();
    now.checked_add(timeout)
        .or_else(|| now.checked_add(Duration::from_secs(365 * 86_400)))
        .unwrap_or(now)
}

fn millis(d: Duration) -> u64 {
    u64::try_from(d.as_millis()).unwrap_or(u64::MAX)
}

fn transient(e: &io::Error) -> bool {
    matches!(
        e.kind(),
        io::ErrorKind::WouldBlock
            | io::ErrorKind::TimedOut
            | io::ErrorKind::Interrupted
            // Windows: an ICMP port-unreachable of an earlier send.
            | io::ErrorKind::ConnectionReset
    )
}

fn handshake(
    command: &UdpSocket,
    settings: &ClientSettings,
    buffer: &mut [u8],
) -> Result<ServerInfo, Error> {
    let request = command::connect_request().map_err(|e| Error::Setting(e.to_string()))?;
    let reply = exchange(
        command,
        settings.server,
        request.as_bytes(),
        NAT_SERVERINFO,
        settings.handshake_timeout,
        buffer,
    )?;
    let Some(len) = reply else {
        return Err(Error::NoServerInfo {
            server: settings.server.to_string(),
            timeout_ms: millis(settings.handshake_timeout),
        });
    };
    let info = ServerInfo::parse(&buffer[..len]).map_err(Error::Decode)?;
    info.protocol_version
        .validate()
        .map_err(|_| Error::UnsupportedVersion {
            server: settings.server.to_string(),
            version: info.protocol_version.to_string(),
        })?;
    Ok(info)
}

/// The advertised data port, or command port + 1 when a server advertises none.
fn data_port(settings: &ClientSettings, info: &ServerInfo) -> u16 {
    match info.connection.data_port {
        0 => settings.server.port().wrapping_add(1),
        port => port,
    }
}

fn join(settings: &ClientSettings, group: Ipv4Addr, port: u16) -> Result<UdpSocket, Error> {
    let socket = shared_udp(SocketAddrV4::new(Ipv4Addr::UNSPECIFIED, port))
        .map_err(|e| Error::io(format!("binding the NatNet data port {port}"), e))?;
    socket
        .join_multicast_v4(&group, &settings.interface)
        .map_err(|e| Error::io(format!("joining multicast group {group}"), e))?;
    Ok(socket)
}

/// A UDP socket bound with `SO_REUSEADDR`, so that every NatNet client on the host can
/// bind the multicast data port (each socket sharing it must set the option).
pub(crate) fn shared_udp(address: SocketAddrV4) -> io::Result<UdpSocket> {
    use socket2::{Domain, Protocol, Socket, Type};
    let socket = Socket::new(Domain::IPV4, Type::DGRAM, Some(Protocol::UDP))?;
    socket.set_reuse_address(true)?;
    socket.bind(&address.into())?;
    Ok(socket.into())
}

/// Sends `request` to the server's command port until a reply with `expected` id comes
/// from there (resending every [`RESEND_INTERVAL`]); other datagrams, such as unicast
/// frames that already flow, are skipped. `Ok(None)` at the timeout.
fn exchange(
    socket: &UdpSocket,
    server: SocketAddrV4,
    request: &[u8],
    expected: u16,
    timeout: Duration,
    buffer: &mut [u8],
) -> Result<Option<usize>, Error> {
    let deadline = deadline_after(timeout);
    let mut next_send = Instant::now();
    loop {
        let now = Instant::now();
        if now >= deadline {
            return Ok(None);
        }
        if now >= next_send {
            match socket.send_to(request, server) {
                Ok(_) => {}
                Err(e) if transient(&e) || e.kind() == io::ErrorKind::ConnectionRefused => {}
                Err(e) => return Err(Error::io(format!("sending a request to {server}"), e)),
            }
            next_send = now + RESEND_INTERVAL;
        }
        let wait = deadline
            .min(next_send)
            .saturating_duration_since(now)
            .max(Duration::from_millis(1));
        socket
            .set_read_timeout(Some(wait))
            .map_err(|e| Error::io("setting the receive timeout", e))?;
        match socket.recv_from(buffer) {
            Ok((len, source)) if source == SocketAddr::V4(server) => {
                if MessageHeader::parse(&buffer[..len]).is_ok_and(|h| h.message_id == expected) {
                    return Ok(Some(len));
                }
            }
            Ok(_) => {}
            Err(e) if transient(&e) || e.kind() == io::ErrorKind::ConnectionRefused => {}
            Err(e) => return Err(Error::io(format!("waiting for {server}"), e)),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use natnet::{LabeledMarker, PlannedBody, SyntheticServer};

    fn marker(id: i32, params: u16, p: [f32; 3]) -> LabeledMarker {
        LabeledMarker {
            id,
            position: p,
            size: 0.04,
            params,
            residual: 0.0,
        }
    }

    #[test]
    fn decodes_markers_bodies_and_timing() {
        let server = SyntheticServer::new(Version::V4_1, 10_000_000);
        let body = PlannedBody::tracked(3, [1.0, 2.0, 3.0], [0.0, 0.0, 0.6, 0.8]);
        let mut frame = server.frame(9, 2.5, &[body]);
        frame.timing.transmit += 20_000; // 2 ms after mid-exposure
        frame.labeled_markers = vec![
            marker(7, 0, [0.1, 0.2, 0.3]),                // model 0: unlabeled
            marker((2 << 16) | 1, 0x08, [9.0, 9.0, 9.0]), // a rigid body's marker
            marker((2 << 16) | 2, 0x10, [0.4, 0.5, 0.6]), // flagged unlabeled
            marker(8, MARKER_OCCLUDED, [5.0, 5.0, 5.0]),  // occluded: stale
        ];
        frame.other_markers = vec![[7.0, 7.0, 7.0]];
        let wire = frame.to_datagram(Version::V4_1).unwrap();
        let got = decode_frame(&wire, Version::V4_1, 10_000_000).unwrap();
        assert_eq!(got.frame_number, 9);
        assert!((got.capture_time_s - 2.5).abs() < 1e-9);
        assert!((got.server_latency_s.unwrap() - 0.002).abs() < 1e-9);
        assert_eq!(got.unlabeled_markers.len(), 2);
        assert!((got.unlabeled_markers[1][2] - 0.6).abs() < 1e-6);
        let b = &got.rigid_bodies[0];
        assert!(b.tracking_valid);
        assert!(
            (b.orientation_wxyz[0] - 0.8).abs() < 1e-6
                && (b.orientation_wxyz[3] - 0.6).abs() < 1e-6
        );
    }

    #[test]
    fn legacy_other_markers_when_no_unlabeled_labeled_ones() {
        let server = SyntheticServer::new(Version::new(3, 0, 0, 0), 0);
        let mut frame = server.frame(1, 4.0, &[]);
        frame.other_markers = vec![[1.0, 2.0, 3.0]];
        let wire = frame.to_datagram(Version::new(3, 0, 0, 0)).unwrap();
        let got = decode_frame(&wire, Version::new(3, 0, 0, 0), 0).unwrap();
        assert_eq!(got.unlabeled_markers, vec![[1.0, 2.0, 3.0]]);
        // No clock frequency: the software timestamp.
        assert_eq!(got.capture_time_s, 4.0);
        assert_eq!(got.server_latency_s, None);
    }

    #[test]
    fn refuses_unsupported_versions_and_other_messages() {
        let wire = SyntheticServer::new(Version::V4_1, 1)
            .datagram(1, 0.0, &[])
            .unwrap();
        assert!(matches!(
            decode_frame(&wire, Version::new(5, 0, 0, 0), 1),
            Err(Error::UnsupportedVersion { .. })
        ));
        assert!(matches!(
            decode_frame(&[1, 0, 0, 0], Version::V4_1, 1),
            Err(Error::Decode(_))
        ));
    }
}
