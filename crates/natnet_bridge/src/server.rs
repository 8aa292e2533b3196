//! A NatNet 4.1 server standing in for Motive (for the simulator and the tests).
//!
//! It binds the command port `PORT` and the data port `PORT + 1` on one IPv4 address. A
//! thread answers the command socket: NAT_CONNECT with SERVERINFO (and registers the
//! sender as a unicast client), NAT_REQUEST_MODELDEF with the rigid bodies' names,
//! NAT_KEEPALIVE (refreshes the client), NAT_ECHOREQUEST (echoes the payload in a
//! NAT_ECHORESPONSE), NAT_DISCONNECT (drops the client), anything else with
//! NAT_UNRECOGNIZED_REQUEST. [`NatNetServer::send_frame`] sends each frame from the data
//! socket to every unicast client (to the address its NAT_CONNECT came from, as Motive
//! does) or, with a multicast group set, to the group only (as Motive in multicast mode;
//! connected clients are still listed by [`NatNetServer::clients`]). A client silent for
//! [`ServerSettings::client_timeout`] is dropped.
//!
//! Allocation per frame: the frame's marker and body vectors and the client list are
//! reused; the `natnet` encoder allocates its payload and its datagram (two `Vec`s) per
//! frame, which `FrameOfData::to_datagram` offers no way to avoid.

use std::io;
use std::net::{Ipv4Addr, SocketAddr, SocketAddrV4, UdpSocket};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, PoisonError};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use natnet::{
    ConnectionInfo, DataSet, FrameOfData, FrameTiming, LabeledMarker, MessageHeader, ModelDef,
    RawSection, RigidBody, RigidBodyDef, ServerInfo, Version, HEADER_LEN, NAT_CONNECT,
    NAT_DISCONNECT, NAT_ECHOREQUEST, NAT_ECHORESPONSE, NAT_KEEPALIVE, NAT_REQUEST_MODELDEF,
    NAT_UNRECOGNIZED_REQUEST,
};

use crate::error::Error;

/// The camera clock of the stand-in: 10 MHz, as Motive's high-resolution clock.
const CLOCK_HZ: u64 = 10_000_000;
/// Labeled-marker params bit 4: unlabeled.
const MARKER_UNLABELED: u16 = 0x10;
/// How often the command thread checks whether it should stop.
const POLL: Duration = Duration::from_millis(20);
/// Attempts at finding a free `PORT`, `PORT + 1` pair when asked for port 0.
const PORT_ATTEMPTS: usize = 64;

/// Settings of a [`NatNetServer`].
#[derive(Debug, Clone, PartialEq)]
pub struct ServerSettings {
    /// The address to bind.
    pub address: Ipv4Addr,
    /// The command port; the data port is the next one. 0 picks a free pair.
    pub port: u16,
    /// A multicast group to send frames to instead of unicast (on the data port).
    pub multicast: Option<Ipv4Addr>,
    /// The rigid bodies, `(streaming id, name)`, listed in the model definitions.
    pub rigid_bodies: Vec<(i32, String)>,
    /// Unicast clients silent for this long are dropped.
    pub client_timeout: Duration,
    /// Mid-exposure to transmit, reported in each frame's timing, s.
    pub simulated_latency_s: f64,
}

impl ServerSettings {
    /// Unicast on `address:port` with the given rigid bodies, 10 s client timeout.
    #[must_use]
    pub fn new(address: Ipv4Addr, port: u16, rigid_bodies: Vec<(i32, String)>) -> Self {
        Self {
            address,
            port,
            multicast: None,
            rigid_bodies,
            client_timeout: Duration::from_secs(10),
            simulated_latency_s: 0.0,
        }
    }
}

/// One rigid body of a frame to send, in the server's (mocap) frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ServerBody {
    /// Streaming id.
    pub id: i32,
    /// Position, m.
    pub position: [f64; 3],
    /// Orientation `[w, x, y, z]`.
    pub orientation_wxyz: [f64; 4],
    /// Whether it is tracked.
    pub tracking_valid: bool,
}

#[derive(Debug, Clone, Copy)]
struct Client {
    address: SocketAddr,
    last_seen: Instant,
}

/// The state shared with the command thread.
#[derive(Debug)]
struct Shared {
    clients: Mutex<Vec<Client>>,
    stop: AtomicBool,
}

/// The stand-in server; see the [module docs](self).
#[derive(Debug)]
pub struct NatNetServer {
    data: UdpSocket,
    command_addr: SocketAddrV4,
    multicast: Option<SocketAddrV4>,
    shared: Arc<Shared>,
    thread: Option<JoinHandle<()>>,
    latency_ticks: u64,
    client_timeout: Duration,
    frame: FrameOfData,
    targets: Vec<SocketAddr>,
}

impl NatNetServer {
    /// Binds both ports and starts the command thread.
    /// # Errors
    /// [`Error::Io`] when a port cannot be bound, [`Error::Encode`] for unencodable names.
    pub fn start(settings: &ServerSettings) -> Result<Self, Error> {
        let (command, data) = bind_pair(
            settings.address,
            settings.port,
            settings.multicast.is_some(),
        )?;
        let command_addr = match command.local_addr() {
            Ok(SocketAddr::V4(a)) => a,
            Ok(other) => return Err(Error::Setting(format!("not IPv4: {other}"))),
            Err(e) => return Err(Error::io("reading the command address", e)),
        };
        let replies = Replies::new(settings, command_addr.port() + 1)?;
        let shared = Arc::new(Shared {
            clients: Mutex::new(Vec::new()),
            stop: AtomicBool::new(false),
        });
        command
            .set_read_timeout(Some(POLL))
            .map_err(|e| Error::io("configuring the command socket", e))?;
        let thread_shared = shared.clone();
        let thread = std::thread::Builder::new()
            .name("natnet-command".into())
            .spawn(move || serve_commands(&command, &replies, &thread_shared))
            .map_err(|e| Error::io("starting the command thread", e))?;
        let multicast = settings
            .multicast
            .map(|group| SocketAddrV4::new(group, command_addr.port() + 1));
        Ok(Self {
            data,
            command_addr,
            multicast,
            shared,
            thread: Some(thread),
            latency_ticks: (settings.simulated_latency_s.max(0.0) * CLOCK_HZ as f64) as u64,
            client_timeout: settings.client_timeout,
            frame: empty_frame(),
            targets: Vec::new(),
        })
    }

    /// The command address (`PORT`); the data port is `PORT + 1`.
    #[must_use]
    pub fn command_addr(&self) -> SocketAddrV4 {
        self.command_addr
    }

    /// The clients that sent NAT_CONNECT and were heard from within the client timeout
    /// (in multicast they send no keep-alives, so they leave the list after it).
    #[must_use]
    pub fn clients(&self) -> Vec<SocketAddr> {
        lock(&self.shared).iter().map(|c| c.address).collect()
    }

    /// Sends one frame to every client: `markers` as unlabeled markers (model 0), the
    /// bodies, mid-exposure at `timestamp_s` on a 10 MHz clock. Returns the number of
    /// datagrams sent.
    /// # Errors
    /// [`Error::Encode`] for a frame the encoder refuses (too large), [`Error::Io`] when
    /// sending fails for another reason than an unreachable client.
    pub fn send_frame(
        &mut self,
        frame_number: i32,
        timestamp_s: f64,
        markers: &[[f64; 3]],
        bodies: &[ServerBody],
    ) -> Result<usize, Error> {
        self.fill(frame_number, timestamp_s, markers, bodies);
        let datagram = self
            .frame
            .to_datagram(Version::V4_1)
            .map_err(Error::Encode)?;
        self.collect_targets();
        let mut sent = 0;
        for target in &self.targets {
            match self.data.send_to(&datagram, target) {
                Ok(_) => sent += 1,
                // A client that went away: its timeout removes it.
                Err(e) if unreachable(&e) => {}
                Err(e) => return Err(Error::io(format!("sending a frame to {target}"), e)),
            }
        }
        Ok(sent)
    }

    fn fill(
        &mut self,
        frame_number: i32,
        timestamp_s: f64,
        markers: &[[f64; 3]],
        bodies: &[ServerBody],
    ) {
        let f = &mut self.frame;
        f.frame_number = frame_number;
        f.labeled_markers.clear();
        f.labeled_markers
            .extend(markers.iter().zip(1..).map(|(m, id)| LabeledMarker {
                id,
                position: m.map(|v| v as f32),
                size: 0.04,
                params: MARKER_UNLABELED,
                residual: 0.0,
            }));
        f.rigid_bodies.clear();
        f.rigid_bodies.extend(bodies.iter().map(|b| {
            let [w, x, y, z] = b.orientation_wxyz.map(|v| v as f32);
            RigidBody {
                id: b.id,
                position: b.position.map(|v| v as f32),
                orientation: [x, y, z, w],
                mean_marker_error: 0.0,
                params: u16::from(b.tracking_valid),
            }
        }));
        let ticks = (timestamp_s.max(0.0) * CLOCK_HZ as f64).round() as u64;
        f.timing.timestamp = timestamp_s;
        f.timing.camera_mid_exposure = ticks;
        f.timing.camera_data_received = ticks;
        f.timing.transmit = ticks.saturating_add(self.latency_ticks);
    }

    fn collect_targets(&mut self) {
        self.targets.clear();
        let timeout = self.client_timeout;
        let mut clients = lock(&self.shared);
        clients.retain(|c| c.last_seen.elapsed() < timeout);
        match self.multicast {
            Some(group) => self.targets.push(SocketAddr::V4(group)),
            None => self.targets.extend(clients.iter().map(|c| c.address)),
        }
    }
}

impl Drop for NatNetServer {
    fn drop(&mut self) {
        self.shared.stop.store(true, Ordering::Relaxed);
        if let Some(thread) = self.thread.take() {
            let _ = thread.join();
        }
    }
}

fn lock(shared: &Shared) -> std::sync::MutexGuard<'_, Vec<Client>> {
    // A panic elsewhere cannot leave the list inconsistent: each update is one call.
    shared
        .clients
        .lock()
        .unwrap_or_else(PoisonError::into_inner)
}

fn unreachable(e: &io::Error) -> bool {
    matches!(
        e.kind(),
        io::ErrorKind::ConnectionRefused
            | io::ErrorKind::ConnectionReset
            | io::ErrorKind::WouldBlock
    )
}

fn empty_frame() -> FrameOfData {
    let empty = || RawSection {
        count: 0,
        payload: Vec::new(),
    };
    FrameOfData {
        frame_number: 0,
        marker_sets: Vec::new(),
        other_markers: Vec::new(),
        rigid_bodies: Vec::new(),
        skeletons: empty(),
        assets: empty(),
        labeled_markers: Vec::new(),
        force_plates: empty(),
        devices: empty(),
        timing: FrameTiming {
            timecode: 0,
            timecode_subframe: 0,
            timestamp: 0.0,
            camera_mid_exposure: 0,
            camera_data_received: 0,
            transmit: 0,
            precision_timestamp_secs: 0,
            precision_timestamp_fractional_secs: 0,
        },
        params: 0,
    }
}

/// Binds `port` and `port + 1`; for port 0, tries free ports until a pair is free. With
/// `multicast`, the data port is shared (`SO_REUSEADDR`) with the clients on this host
/// that bind it to receive the group.
fn bind_pair(
    address: Ipv4Addr,
    port: u16,
    multicast: bool,
) -> Result<(UdpSocket, UdpSocket), Error> {
    let bind = |p: u16| UdpSocket::bind(SocketAddrV4::new(address, p));
    let bind_data = |p: u16| {
        if multicast {
            crate::client::shared_udp(SocketAddrV4::new(address, p))
        } else {
            bind(p)
        }
    };
    if port != 0 {
        let command = bind(port).map_err(|e| Error::io(format!("binding {address}:{port}"), e))?;
        let data_port = port
            .checked_add(1)
            .ok_or_else(|| Error::Setting("port 65535 has no data port".into()))?;
        let data = bind_data(data_port)
            .map_err(|e| Error::io(format!("binding {address}:{data_port}"), e))?;
        return Ok((command, data));
    }
    for _ in 0..PORT_ATTEMPTS {
        let command = bind(0).map_err(|e| Error::io(format!("binding {address}:0"), e))?;
        let Ok(SocketAddr::V4(local)) = command.local_addr() else {
            continue;
        };
        let Some(data_port) = local.port().checked_add(1) else {
            continue;
        };
        if let Ok(data) = bind_data(data_port) {
            return Ok((command, data));
        }
    }
    Err(Error::Setting(format!("no free port pair on {address}")))
}

/// The fixed replies, encoded once.
#[derive(Debug)]
struct Replies {
    server_info: Vec<u8>,
    model_def: Vec<u8>,
}

impl Replies {
    fn new(settings: &ServerSettings, data_port: u16) -> Result<Self, Error> {
        let info = ServerInfo {
            application_name: "hitter-rs natnet_bridge".into(),
            server_version: Version::new(0, 1, 0, 0),
            protocol_version: Version::V4_1,
            high_res_clock_frequency: CLOCK_HZ,
            connection: ConnectionInfo {
                data_port,
                multicast: settings.multicast.is_some(),
                multicast_group: settings.multicast.unwrap_or(Ipv4Addr::UNSPECIFIED).octets(),
            },
        };
        let model = ModelDef {
            datasets: settings
                .rigid_bodies
                .iter()
                .map(|(id, name)| {
                    DataSet::RigidBody(RigidBodyDef {
                        name: name.clone(),
                        id: *id,
                        parent_id: -1,
                        offset: [0.0; 3],
                        tail: vec![0, 0, 0, 0], // no marker descriptions
                    })
                })
                .collect(),
        };
        Ok(Self {
            server_info: info.to_datagram().map_err(Error::Encode)?,
            model_def: model.to_datagram(Version::V4_1).map_err(Error::Encode)?,
        })
    }
}

fn serve_commands(socket: &UdpSocket, replies: &Replies, shared: &Shared) {
    let mut buffer = vec![0u8; 65_536];
    while !shared.stop.load(Ordering::Relaxed) {
        let Ok((len, source)) = socket.recv_from(&mut buffer) else {
            continue; // timeouts, and errors that a later receive repeats harmlessly
        };
        let Some(reply) = answer(&buffer[..len], source, replies, shared) else {
            continue;
        };
        let _ = socket.send_to(&reply, source);
        // A client gets frames only after its SERVERINFO: a frame before it
        // would reach a client that does not know the version yet.
        if MessageHeader::parse(&buffer[..len]).is_ok_and(|h| h.message_id == NAT_CONNECT) {
            register(shared, source);
        }
    }
}

/// The reply to one command datagram (None: no reply).
fn answer(
    datagram: &[u8],
    source: SocketAddr,
    replies: &Replies,
    shared: &Shared,
) -> Option<Vec<u8>> {
    let header = MessageHeader::parse(datagram).ok()?;
    match header.message_id {
        NAT_CONNECT => Some(replies.server_info.clone()),
        NAT_REQUEST_MODELDEF => Some(replies.model_def.clone()),
        NAT_KEEPALIVE => {
            touch(shared, source);
            None
        }
        NAT_DISCONNECT => {
            lock(shared).retain(|c| c.address != source);
            None
        }
        NAT_ECHOREQUEST => Some(echo(&datagram[HEADER_LEN..])),
        _ => Some(empty_message(NAT_UNRECOGNIZED_REQUEST)),
    }
}

fn register(shared: &Shared, address: SocketAddr) {
    let mut clients = lock(shared);
    let now = Instant::now();
    match clients.iter_mut().find(|c| c.address == address) {
        Some(c) => c.last_seen = now,
        None => clients.push(Client {
            address,
            last_seen: now,
        }),
    }
}

fn touch(shared: &Shared, address: SocketAddr) {
    if let Some(c) = lock(shared).iter_mut().find(|c| c.address == address) {
        c.last_seen = Instant::now();
    }
}

fn echo(payload: &[u8]) -> Vec<u8> {
    // A payload that does not fit the u16 size cannot arrive in one IPv4 datagram anyway.
    let payload = &payload[..payload.len().min(usize::from(u16::MAX))];
    let mut out = empty_message(NAT_ECHORESPONSE);
    out[2..4].copy_from_slice(&(payload.len() as u16).to_le_bytes());
    out.extend_from_slice(payload);
    out
}

fn empty_message(id: u16) -> Vec<u8> {
    let mut out = Vec::with_capacity(HEADER_LEN);
    out.extend_from_slice(&id.to_le_bytes());
    out.extend_from_slice(&0u16.to_le_bytes());
    out
}
