//! Our NatNetServer to our NatNetClient: a ball marker and a rigid body named "pelvis" at
//! 360 Hz for 0.2 s, the values seen within f32 precision; the commands the server answers.

mod common;

use std::net::{Ipv4Addr, UdpSocket};
use std::time::{Duration, Instant};

use natnet_bridge::{
    BallPickerConfig, Calibration, ClientSettings, MocapSource, NatNetClient, NatNetServer,
    ServerBody, ServerSettings,
};

const RATE_HZ: f64 = 360.0;
const FRAMES: i32 = 72;

fn ball(k: i32) -> [f64; 3] {
    // Motive y-up: (x, height, −y_table).
    let t = f64::from(k) / RATE_HZ;
    [
        1.2 - 7.0 * t,
        0.35 + 2.0 * t - 4.905 * t * t,
        -0.1 + 0.5 * t,
    ]
}

fn pelvis(k: i32) -> ServerBody {
    let a = 0.3 + 0.001 * f64::from(k);
    ServerBody {
        id: 4,
        position: [-1.9, 0.78, 0.01 * f64::from(k)],
        // A rotation by a about y (Motive's up): w = cos(a/2), y = sin(a/2).
        orientation_wxyz: [(a / 2.0).cos(), 0.0, (a / 2.0).sin(), 0.0],
        tracking_valid: k != 10,
    }
}

fn server() -> NatNetServer {
    let settings = ServerSettings::new(
        Ipv4Addr::LOCALHOST,
        0,
        vec![(4, "pelvis".into()), (9, "racket".into())],
    );
    NatNetServer::start(&settings).unwrap()
}

fn close(a: &[f64], b: &[f64]) -> bool {
    // f32 on the wire: relative 6e-8, plus a little for values near zero.
    a.iter()
        .zip(b)
        .all(|(x, y)| (x - y).abs() <= 1e-6 * (1.0 + y.abs()))
}

#[test]
fn ball_and_pelvis_arrive_within_f32_precision() {
    let mut server = server();
    let mut client =
        NatNetClient::connect(&ClientSettings::unicast(server.command_addr())).unwrap();
    assert_eq!(client.version(), natnet::Version::V4_1);
    let names: Vec<String> = client
        .rigid_bodies()
        .iter()
        .map(|(_, n)| n.to_string())
        .collect();
    assert_eq!(names, ["pelvis", "racket"]);
    common::wait_until("the client registered", || server.clients().len() == 1);

    let sender = std::thread::spawn(move || {
        let start = Instant::now();
        for k in 0..FRAMES {
            let due = start + Duration::from_secs_f64(f64::from(k) / RATE_HZ);
            std::thread::sleep(due.saturating_duration_since(Instant::now()));
            let sent = server
                .send_frame(k, 50.0 + f64::from(k) / RATE_HZ, &[ball(k)], &[pelvis(k)])
                .unwrap();
            assert_eq!(sent, 1);
        }
        server
    });

    let mut source = MocapSource::new(
        Calibration::motive_y_up(),
        BallPickerConfig::default(),
        "pelvis",
    );
    let end = Instant::now() + common::DEADLINE;
    let mut seen = Vec::new();
    while seen.len() < FRAMES as usize && Instant::now() < end {
        let Some(frame) = client.receive(Duration::from_millis(100)).unwrap() else {
            continue;
        };
        let k = frame.frame_number;
        assert!(
            close(&frame.unlabeled_markers[0], &ball(k)),
            "frame {k}: {:?}",
            frame.unlabeled_markers
        );
        let body = frame.rigid_body("pelvis").expect("pelvis");
        assert!(close(&body.position, &pelvis(k).position));
        assert!(close(&body.orientation_wxyz, &pelvis(k).orientation_wxyz));
        assert_eq!(body.tracking_valid, k != 10);
        assert!((frame.capture_time_s - (50.0 + f64::from(k) / RATE_HZ)).abs() < 1e-6);
        let out = source.process(&frame);
        // In the table frame (z up): the ball is (x, −z, y) of Motive's.
        let b = ball(k);
        if k > 0 {
            assert!(out.ball_valid, "frame {k}");
            assert!(
                close(&out.ball, &[b[0], -b[2], b[1]]),
                "frame {k}: {:?}",
                out.ball
            );
        }
        assert_eq!(out.base_valid, k != 10);
        seen.push(k);
    }
    let server = sender.join().unwrap();
    assert_eq!(
        seen,
        (0..FRAMES).collect::<Vec<_>>(),
        "every frame, in order"
    );
    assert_eq!(client.stats().decode_errors, 0);
    assert_eq!(source.latency().server_latency().samples, FRAMES as usize);

    drop(client); // sends NAT_DISCONNECT
    common::wait_until("the client dropped", || server.clients().is_empty());
}

#[test]
fn the_server_answers_echo_and_refuses_unknown_requests() {
    let server = server();
    let socket = UdpSocket::bind((Ipv4Addr::LOCALHOST, 0)).unwrap();
    socket.set_read_timeout(Some(common::DEADLINE)).unwrap();
    let mut buf = [0u8; 1024];
    socket
        .send_to(&[12, 0, 3, 0, 7, 8, 9], server.command_addr())
        .unwrap();
    let (n, _) = socket.recv_from(&mut buf).unwrap();
    assert_eq!(&buf[..n], &[13, 0, 3, 0, 7, 8, 9]);
    socket
        .send_to(&[42, 0, 0, 0], server.command_addr())
        .unwrap();
    let (n, _) = socket.recv_from(&mut buf).unwrap();
    assert_eq!(&buf[..n], &[100, 0, 0, 0]);
    // Not a client: nothing registered by echo or unknown requests.
    assert!(server.clients().is_empty());
}

#[test]
fn two_clients_both_receive() {
    let mut server = server();
    let mut a = NatNetClient::connect(&ClientSettings::unicast(server.command_addr())).unwrap();
    let mut b = NatNetClient::connect(&ClientSettings::unicast(server.command_addr())).unwrap();
    common::wait_until("two clients", || server.clients().len() == 2);
    assert_eq!(server.send_frame(1, 1.0, &[ball(1)], &[]).unwrap(), 2);
    for client in [&mut a, &mut b] {
        let frame = client.receive(common::DEADLINE).unwrap().expect("a frame");
        assert_eq!(frame.frame_number, 1);
    }
}

/// Multicast on this host: the server streams to a group from the default interface (with
/// multicast loop-back), the client joins it there. Skipped, saying so, where the host
/// has no multicast route (a sandbox without network).
#[test]
fn multicast_frames_reach_a_client_on_the_same_host() {
    let group = Ipv4Addr::new(239, 255, 42, 99);
    let mut settings = ServerSettings::new(Ipv4Addr::UNSPECIFIED, 0, vec![(4, "pelvis".into())]);
    settings.multicast = Some(group);
    let mut server = NatNetServer::start(&settings).unwrap();
    let command = std::net::SocketAddrV4::new(Ipv4Addr::LOCALHOST, server.command_addr().port());
    let mut client = match NatNetClient::connect(&ClientSettings::multicast(command, group)) {
        Ok(client) => client,
        Err(e) => return eprintln!("skipped: cannot join {group}: {e}"),
    };
    assert!(client.server_info().connection.multicast);
    // Listed as connected, though frames go to the group only.
    common::wait_until("the client listed", || server.clients().len() == 1);
    let end = Instant::now() + Duration::from_secs(5);
    let mut k = 0;
    let frame = loop {
        if Instant::now() > end {
            return eprintln!("skipped: no multicast loop-back on this host");
        }
        if let Err(e) = server.send_frame(k, 1.0 + f64::from(k) / RATE_HZ, &[ball(k)], &[pelvis(k)])
        {
            return eprintln!("skipped: cannot send to {group}: {e}");
        }
        k += 1;
        if let Some(frame) = client.receive(Duration::from_millis(50)).unwrap() {
            break frame;
        }
    };
    let k = frame.frame_number;
    assert!(close(&frame.unlabeled_markers[0], &ball(k)));
    assert!(close(
        &frame.rigid_body("pelvis").unwrap().position,
        &pelvis(k).position
    ));
}
