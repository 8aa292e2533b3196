"""`hitter sim serve`'s NatNet server against an independent peer: the PyPI package
`natnet` (Tim Schneider's python-natnet-client, MIT, a port of NaturalPoint's own
PythonClient), none of our code on the client side.

What that client does in unicast (natnet 0.3.0, nat_net_client.py): it binds its
command socket to (local_ip_address, ephemeral port), sends NAT_CONNECT ("Ping\\0",
no version bytes) from it, and, before every receive on it, a NAT_KEEPALIVE. It also
binds a data socket, but in unicast to ("", 0): an ephemeral port it never tells the
server about, so frames can only reach it the way Motive sends them in unicast, to the
address the NAT_CONNECT came from; it parses every message type on either socket. That
is what our server does (frames from the data port PORT+1 to the client's command
socket), so this test exercises that path: every frame and the model definitions reach
the client on its command socket.

The pose is checked in Motive's default Y-up frame (mocap (x, y, z) = (x, z, -y) of the
table frame, whose origin is the centre of the table's top surface, 0.76 m above the
floor: a pelvis standing 0.5..1.0 m above the floor has mocap y within -0.26..0.24).

Waits are conditions with generous deadlines; no assertion on wall-clock time. Skips
without the `natnet` package unless HITTER_REQUIRE_NATNET_PEER=1, where it fails.
"""

import math
import os
import threading
import time

import pytest

from conftest import Proc, free_port_pair
from standin_fixture import dds_domain  # noqa: F401 (a fixture)

READY_DEADLINE = 120.0  # s, for the "waiting for" line (a debug build on a busy machine)
CONNECT_DEADLINE = 10.0  # s, for the client's SERVERINFO
FRAMES_DEADLINE = 30.0  # s, for FRAMES frames
MODELDEF_DEADLINE = 10.0  # s
STOP_DEADLINE = 20.0  # s, from SIGINT to the exit
FRAMES = 100
RATE_HZ = 360.0
TABLE_HEIGHT = 0.76  # m, the table frame's origin above the floor (docs/mocap.md)


def natnet_client_class():
    try:
        import natnet
    except ImportError as e:
        msg = (f"the PyPI package natnet==0.3.0 is not importable ({e}): "
               "install tests/python/requirements.txt (scripts/python-env)")
        if os.environ.get("HITTER_REQUIRE_NATNET_PEER") == "1":
            pytest.fail("HITTER_REQUIRE_NATNET_PEER=1 but " + msg)
        pytest.skip(msg)
    assert hasattr(natnet, "NatNetClient"), f"{natnet.__file__} is not python-natnet-client"
    return natnet.NatNetClient


def wait_until(cond, predicate, deadline):
    end = time.monotonic() + deadline
    with cond:
        while not predicate():
            left = end - time.monotonic()
            if left <= 0:
                return False
            cond.wait(left)
    return True


def rotate(q_xyzw, v):
    """v turned by the unit quaternion q (x, y, z, w)."""
    x, y, z, w = q_xyzw
    # v + 2 r × (r × v + w v), r = (x, y, z)
    cx = y * v[2] - z * v[1] + w * v[0]
    cy = z * v[0] - x * v[2] + w * v[1]
    cz = x * v[1] - y * v[0] + w * v[2]
    return (v[0] + 2 * (y * cz - z * cy),
            v[1] + 2 * (z * cx - x * cz),
            v[2] + 2 * (x * cy - y * cx))


def test_natnet_package_client_receives_sim_serve_stream(dds_domain, capsys):
    NatNetClient = natnet_client_class()
    port = free_port_pair()
    serve = Proc(["sim", "serve", "--domain", dds_domain, "--interface", "lo", "--natnet", f"127.0.0.1:{port}",
                   "--connect-timeout", "60"])
    client = None
    try:
        serve.wait_for("waiting for `hitter run robot`", READY_DEADLINE)

        cond = threading.Condition()
        frames, descriptions = [], []

        def on_frame(frame):
            with cond:
                frames.append(frame)
                cond.notify_all()

        def on_descriptions(d):
            with cond:
                descriptions.append(d)
                cond.notify_all()

        client = NatNetClient(server_ip_address="127.0.0.1", local_ip_address="127.0.0.1",
                              command_port=port, data_port=port + 1, use_multicast=False)
        client.on_data_frame_received_event.handlers.append(on_frame)
        client.on_data_description_received_event.handlers.append(on_descriptions)
        client.connect(timeout=CONNECT_DEADLINE)  # TimeoutError without a SERVERINFO
        info = client.server_info
        assert info is not None and client.connected
        assert info.nat_net_protocol_version.truncate(2) == client.protocol_version.truncate(2)
        assert info.nat_net_protocol_version.components[:2] == (4, 1), info
        client.run_async()

        client.request_modeldef()
        assert wait_until(cond, lambda: bool(descriptions), MODELDEF_DEADLINE), \
            f"no NAT_MODELDEF within {MODELDEF_DEADLINE} s"
        assert wait_until(cond, lambda: len(frames) >= FRAMES, FRAMES_DEADLINE), \
            f"{len(frames)} frames within {FRAMES_DEADLINE} s; stderr:\n{serve.stderr()}"
        client.stop_async()
        with cond:
            frames = list(frames)
            descriptions = list(descriptions)
    finally:
        if client is not None:
            client.shutdown()  # before the server goes: no keep-alives into a closed port
        code, killed = serve.interrupt(STOP_DEADLINE)

    assert not killed, f"sim serve still running {STOP_DEADLINE} s after SIGINT; " \
                       f"stderr:\n{serve.stderr()}"
    assert "panicked" not in serve.stderr(), serve.stderr()
    # Stopped before the protocol was played: exit 1, saying why.
    assert code == 1 and "stopped by a signal" in serve.stderr(), f"exit code {code}; stderr:\n{serve.stderr()}"

    # The client prints a warning for a header size that disagrees with the datagram's.
    assert "Warning" not in capsys.readouterr().out

    # Model definitions: one rigid body, `pelvis`, id 1.
    d = descriptions[0]
    assert [(rb.name, rb.id_num) for rb in d.rigid_bodies] == [("pelvis", 1)], d
    assert not d.marker_sets and not d.skeletons and not d.assets, d

    # Frames: the pelvis alone, tracked, no markers, in the Y-up frame.
    for f in frames:
        assert [rb.id_num for rb in f.rigid_bodies] == [1], f
        assert f.labeled_markers == () and f.unlabeled_marker_pos == () and f.marker_sets == (), f
        assert f.skeletons == () and f.assets == (), f
        rb = f.rigid_bodies[0]
        assert rb.tracking_valid is True, f
        x, y, z = rb.pos
        assert x < -1.0, rb  # our side of the table (x_table < -1)
        assert 0.5 <= y + TABLE_HEIGHT <= 1.0, rb  # pelvis 0.5..1.0 m above the floor
        assert abs(z) < 0.5, rb  # near the table's long axis (|y_table| < 0.5)
        assert abs(math.sqrt(sum(c * c for c in rb.rot)) - 1.0) < 1e-5, rb
        up = rotate(rb.rot, (0.0, 0.0, 1.0))  # the pelvis' own z (up when standing)
        assert up[1] > 0.9, (rb, up)  # is Motive's up, +y

    numbers = [f.prefix.frame_number for f in frames]
    stamps = [f.suffix.timestamp for f in frames]
    assert all(b > a for a, b in zip(numbers, numbers[1:])), numbers
    assert all(b > a for a, b in zip(stamps, stamps[1:])), stamps
    # Per frame number (a datagram lost on the way would only widen one gap).
    steps = [(t1 - t0) / (n1 - n0)
             for (n0, t0), (n1, t1) in zip(zip(numbers, stamps), list(zip(numbers, stamps))[1:])]
    mean = sum(steps) / len(steps)
    assert abs(mean * RATE_HZ - 1.0) < 0.1, (mean, steps[:10])
