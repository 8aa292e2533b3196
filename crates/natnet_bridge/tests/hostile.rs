//! Hostile datagrams give errors, never panics: truncated frames, random bytes, huge
//! counts, to the decoder, to a connected client and to our server.

mod common;

use std::net::{Ipv4Addr, UdpSocket};
use std::time::Duration;

use natnet::{PlannedBody, SyntheticServer, Version};
use natnet_bridge::{decode_frame, ClientSettings, NatNetClient, NatNetServer, ServerSettings};

const VERSIONS: [Version; 4] = [
    Version::new(3, 0, 0, 0),
    Version::new(3, 1, 0, 0),
    Version::new(4, 0, 0, 0),
    Version::V4_1,
];

fn valid(version: Version) -> Vec<u8> {
    let server = SyntheticServer::new(version, 1_000_000);
    let mut frame = server.frame(
        5,
        1.0,
        &[PlannedBody::tracked(
            1,
            [1.0, 2.0, 3.0],
            [0.0, 0.0, 0.0, 1.0],
        )],
    );
    frame.other_markers = vec![[0.1, 0.2, 0.3]];
    frame.to_datagram(version).unwrap()
}

/// A deterministic generator (no test dependency on a random crate).
fn lcg(seed: &mut u64) -> u64 {
    *seed = seed
        .wrapping_mul(6_364_136_223_846_793_005)
        .wrapping_add(1_442_695_040_888_963_407);
    *seed >> 33
}

#[test]
fn every_truncation_is_an_error() {
    for version in VERSIONS {
        let wire = valid(version);
        assert!(decode_frame(&wire, version, 1_000_000).is_ok());
        for len in 0..wire.len() {
            assert!(
                decode_frame(&wire[..len], version, 1_000_000).is_err(),
                "{version} len {len}"
            );
        }
    }
}

#[test]
fn random_bytes_and_bit_flips_never_panic() {
    let mut seed = 1;
    for version in VERSIONS {
        let wire = valid(version);
        for _ in 0..5_000 {
            let len = (lcg(&mut seed) % 600) as usize;
            let mut bytes: Vec<u8> = (0..len).map(|_| lcg(&mut seed) as u8).collect();
            if bytes.len() >= 2 && lcg(&mut seed).is_multiple_of(2) {
                bytes[0] = 7; // a FrameOfData id, so the frame decoder runs
                bytes[1] = 0;
            }
            let _ = decode_frame(&bytes, version, 1_000_000);
            let mut flipped = wire.clone();
            let at = (lcg(&mut seed) as usize) % flipped.len();
            flipped[at] ^= 1 << (lcg(&mut seed) % 8);
            let _ = decode_frame(&flipped, version, 1_000_000);
        }
    }
}

#[test]
fn huge_counts_are_errors_without_allocating_them() {
    for version in VERSIONS {
        let wire = valid(version);
        // Payload offset 4 (after the frame number) is the marker-set count; in 4.1 the
        // sized sections follow, each count with a byte size.
        for at in [8, 12, 16, 20, 24] {
            for count in [i32::MAX, -1, 0x4000_0000] {
                let mut bad = wire.clone();
                if at + 4 <= bad.len() {
                    bad[at..at + 4].copy_from_slice(&count.to_le_bytes());
                    let _ = decode_frame(&bad, version, 1_000_000);
                }
            }
        }
        let mut bad = wire.clone();
        bad[8..12].copy_from_slice(&i32::MAX.to_le_bytes());
        assert!(decode_frame(&bad, version, 1_000_000).is_err(), "{version}");
    }
}

#[test]
fn a_client_skips_hostile_datagrams_and_keeps_streaming() {
    let mut server = NatNetServer::start(&ServerSettings::new(
        Ipv4Addr::LOCALHOST,
        0,
        vec![(1, "pelvis".into())],
    ))
    .unwrap();
    let mut client =
        NatNetClient::connect(&ClientSettings::unicast(server.command_addr())).unwrap();
    common::wait_until("the client registered", || server.clients().len() == 1);
    let client_addr = server.clients()[0];
    // From the server's IP (loopback), so the client's source filter lets them in.
    let attacker = UdpSocket::bind((Ipv4Addr::LOCALHOST, 0)).unwrap();
    let mut seed = 3;
    let mut sent_bad = 0;
    for len in [0, 1, 3, 4, 5, 17, 300, 9_000] {
        let mut bytes: Vec<u8> = (0..len).map(|_| lcg(&mut seed) as u8).collect();
        if len >= 4 {
            bytes[..2].copy_from_slice(&7u16.to_le_bytes());
        }
        attacker.send_to(&bytes, client_addr).unwrap();
        sent_bad += u64::from(len >= 2);
    }
    server.send_frame(77, 2.0, &[[0.0, 1.0, 0.0]], &[]).unwrap();
    let frame = loop {
        if let Some(frame) = client.receive(common::DEADLINE).unwrap() {
            break frame;
        }
    };
    assert_eq!(frame.frame_number, 77);
    let stats = client.stats();
    assert!(
        stats.decode_errors + stats.other >= sent_bad - 1,
        "{stats:?}"
    );
    assert!(client.last_error().is_some());
}

#[test]
fn the_server_survives_hostile_commands() {
    let server = NatNetServer::start(&ServerSettings::new(Ipv4Addr::LOCALHOST, 0, vec![])).unwrap();
    let attacker = UdpSocket::bind((Ipv4Addr::LOCALHOST, 0)).unwrap();
    let mut seed = 9;
    for len in 0..200 {
        let bytes: Vec<u8> = (0..len).map(|_| lcg(&mut seed) as u8).collect();
        attacker.send_to(&bytes, server.command_addr()).unwrap();
    }
    // Still answers a client afterwards.
    let settings = ClientSettings {
        handshake_timeout: Duration::from_secs(10),
        ..ClientSettings::unicast(server.command_addr())
    };
    let client = NatNetClient::connect(&settings).unwrap();
    assert_eq!(
        client.server_info().application_name,
        "hitter-rs natnet_bridge"
    );
}
