//! `check` against a NatNet server that is not ours: one built here from the `natnet`
//! crate's own encoders (`SyntheticServer`, `ServerInfo`, `ModelDef`), answering on
//! 127.0.0.1 with free ports, streaming unicast to the NAT_CONNECT sender as Motive does.

mod common;

use std::net::{Ipv4Addr, SocketAddr, UdpSocket};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::Duration;

use natnet::{
    ConnectionInfo, DataSet, MessageHeader, ModelDef, PlannedBody, RigidBodyDef, ServerInfo,
    SyntheticServer, Version, NAT_CONNECT, NAT_KEEPALIVE, NAT_REQUEST_MODELDEF,
};
use natnet_bridge::{check, CheckSettings, Error};

const RATE_HZ: f64 = 240.0;

struct Foreign {
    command_addr: SocketAddr,
    keepalives: Arc<AtomicU64>,
    stop: Arc<AtomicBool>,
    threads: Vec<JoinHandle<()>>,
}

impl Drop for Foreign {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        for t in self.threads.drain(..) {
            t.join().unwrap();
        }
    }
}

fn model() -> ModelDef {
    let body = |name: &str, id| {
        DataSet::RigidBody(RigidBodyDef {
            name: name.into(),
            id,
            parent_id: -1,
            offset: [0.0; 3],
            tail: vec![0, 0, 0, 0],
        })
    };
    ModelDef {
        datasets: vec![body("pelvis", 1), body("racket", 2)],
    }
}

/// Motive-like frame k: a ball flying in Motive's y-up frame, a static ghost on the
/// floor, as legacy "other markers" (NatNet 3) or model-0 labeled markers (4.x).
fn frame(server: &SyntheticServer, k: i32) -> Vec<u8> {
    let t = f64::from(k) / RATE_HZ;
    let body = PlannedBody::tracked(1, [-2.0, 0.8, 0.0], [0.0, 0.0, 0.0, 1.0]);
    let mut frame = server.frame(k, 10.0 + t, &[body]);
    let ball = [
        (1.0 - 5.0 * t) as f32,
        (0.4 + 1.0 * t - 4.9 * t * t) as f32,
        0.1,
    ];
    let ghost = [0.5, -0.7, 0.0];
    if server.version.major == 3 {
        frame.other_markers = vec![ball, ghost];
    } else {
        frame.labeled_markers = [ball, ghost]
            .iter()
            .zip(1..)
            .map(|(p, id)| natnet::LabeledMarker {
                id,
                position: *p,
                size: 0.04,
                params: 0x10,
                residual: 0.0,
            })
            .collect();
    }
    frame.to_datagram(server.version).unwrap()
}

/// Starts the foreign server; `streams` false answers commands but sends no frames.
fn start(version: Version, streams: bool) -> Foreign {
    let command = UdpSocket::bind((Ipv4Addr::LOCALHOST, 0)).unwrap();
    let data = UdpSocket::bind((Ipv4Addr::LOCALHOST, 0)).unwrap();
    let command_addr = command.local_addr().unwrap();
    let data_port = data.local_addr().unwrap().port();
    command
        .set_read_timeout(Some(Duration::from_millis(10)))
        .unwrap();
    let synthetic = SyntheticServer::new(version, 1_000_000);
    let info = ServerInfo {
        application_name: "foreign".into(),
        server_version: Version::new(3, 1, 0, 0),
        protocol_version: version,
        high_res_clock_frequency: 1_000_000,
        connection: ConnectionInfo {
            data_port,
            multicast: false,
            multicast_group: [0; 4],
        },
    }
    .to_datagram()
    .unwrap();
    let model = if version.validate().is_ok() {
        synthetic.model_def_datagram(&model()).unwrap()
    } else {
        Vec::new()
    };
    let client: Arc<Mutex<Option<SocketAddr>>> = Arc::default();
    let keepalives = Arc::new(AtomicU64::new(0));
    let stop = Arc::new(AtomicBool::new(false));
    let commands = {
        let (client, keepalives, stop) = (client.clone(), keepalives.clone(), stop.clone());
        std::thread::spawn(move || {
            let mut buf = [0u8; 2048];
            while !stop.load(Ordering::Relaxed) {
                let Ok((n, from)) = command.recv_from(&mut buf) else {
                    continue;
                };
                match MessageHeader::parse(&buf[..n]).unwrap().message_id {
                    NAT_CONNECT => {
                        *client.lock().unwrap() = Some(from);
                        command.send_to(&info, from).unwrap();
                    }
                    NAT_REQUEST_MODELDEF => {
                        command.send_to(&model, from).unwrap();
                    }
                    NAT_KEEPALIVE => {
                        keepalives.fetch_add(1, Ordering::Relaxed);
                    }
                    _ => {}
                }
            }
        })
    };
    let frames = {
        let stop = stop.clone();
        std::thread::spawn(move || {
            let mut k = 0;
            while !stop.load(Ordering::Relaxed) {
                std::thread::sleep(Duration::from_secs_f64(1.0 / RATE_HZ));
                let target = *client.lock().unwrap();
                if let (Some(target), true) = (target, streams) {
                    let _ = data.send_to(&frame(&synthetic, k), target);
                    k += 1;
                }
            }
        })
    };
    Foreign {
        command_addr,
        keepalives,
        stop,
        threads: vec![commands, frames],
    }
}

fn settings(server: &Foreign, seconds: f64) -> CheckSettings {
    let mut s = CheckSettings::new(server.command_addr.to_string());
    s.seconds = seconds;
    s
}

fn check_version(version: Version) {
    let server = start(version, true);
    let report = check(&settings(&server, 0.3)).unwrap();
    assert!(report.frames >= 10, "{report:?}");
    // On the capture clock, the rate is exact whatever the sender's pacing.
    assert!((report.rate_hz - RATE_HZ).abs() < 1e-3, "{report:?}");
    assert_eq!(report.rigid_bodies, ["pelvis", "racket"]);
    assert_eq!(report.unlabeled_markers_median, 2.0);
    // Every frame but the first (a new ball needs confirmation) has the ball; the static
    // ghost on the floor never counts.
    assert_eq!(report.ball_frames, report.frames - 1, "{report:?}");
    let json = serde_json::to_string(&report).unwrap();
    assert!(json.contains("\"unlabeled_markers_median\":2.0"), "{json}");
}

#[test]
fn check_reads_a_natnet_3_1_server() {
    check_version(Version::new(3, 1, 0, 0));
}

#[test]
fn check_reads_a_natnet_4_0_server() {
    check_version(Version::new(4, 0, 0, 0));
}

#[test]
fn check_reads_a_natnet_4_1_server_and_keeps_it_alive() {
    let server = start(Version::V4_1, true);
    let report = check(&settings(&server, 1.3)).unwrap();
    assert!(report.frames >= 10, "{report:?}");
    common::wait_until("a NAT_KEEPALIVE", || {
        server.keepalives.load(Ordering::Relaxed) >= 1
    });
}

#[test]
fn an_unsupported_version_is_refused_clearly() {
    let server = start(Version::new(5, 0, 0, 0), false);
    let err = check(&settings(&server, 0.1)).unwrap_err();
    assert!(matches!(err, Error::UnsupportedVersion { .. }), "{err}");
    let text = err.to_string();
    assert!(
        text.contains("speaks protocol 5.0.0.0; supported: 3.0, 3.1, 4.0, 4.1"),
        "{text}"
    );
}

#[test]
fn a_server_that_does_not_stream_gives_the_no_frames_error() {
    let server = start(Version::V4_1, false);
    let err = check(&settings(&server, 0.1)).unwrap_err().to_string();
    assert_eq!(
        err,
        format!("no NatNet frames from {} within 1 s", server.command_addr)
    );
}
