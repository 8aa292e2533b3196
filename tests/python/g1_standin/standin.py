#!/usr/bin/env python3
"""A stand-in Unitree G1 robot on DDS for tests (runs under .venv-dds: Python 3.10,
PyPI cyclonedds==0.10.2).

Publishes rt/lowstate (unitree_hg LowState_) at --rate Hz with a valid CRC, and
records every rt/lowcmd and rt/arm_sdk (LowCmd_) it receives, with its own CRC
check, as JSON lines.  Written from /work/shared/robots/g1/DDS.md, independently
of the project's Rust code.  See README.md next to this file.
"""

import argparse
import json
import os
import signal
import sys
import threading
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import g1_layout as L  # noqa: E402


def parse_args(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--domain", type=int, required=True, help="DDS domain id")
    p.add_argument("--interface", default="lo", help="network interface named in the Cyclone config (default lo)")
    p.add_argument("--seconds", type=float, default=None,
                   help="run this long, then exit 0 (default: until SIGTERM/SIGINT)")
    p.add_argument("--rate", type=float, default=500.0, help="rt/lowstate rate in Hz (default 500)")
    p.add_argument("--q", default=None,
                   help="29 comma-separated joint angles in SDK order (default: the standing pose of SOURCE.md)")
    p.add_argument("--mode-machine", type=int, default=5, help="LowState_.mode_machine (default 5)")
    p.add_argument("--mode-pr", type=int, default=0, help="LowState_.mode_pr (default 0)")
    p.add_argument("--bad-crc-every", type=int, default=0, metavar="N",
                   help="corrupt the CRC of every Nth rt/lowstate message (messages N, 2N, ...; 0 = never)")
    p.add_argument("--stop-after", type=float, default=None, metavar="S",
                   help="stop publishing rt/lowstate after S seconds, keep listening for commands")
    p.add_argument("--record", default=None, metavar="FILE",
                   help="write one JSON line per received rt/lowcmd / rt/arm_sdk message")
    p.add_argument("--ready-file", default=None, metavar="F",
                   help="create F (JSON: pid, domain, q as float32, ...) once the writer and readers exist")
    p.add_argument("--quiet", action="store_true", help="no progress messages on stderr")
    a = p.parse_args(argv)
    if a.q is None:
        a.q = list(L.STANDING_Q)
    else:
        a.q = [float(x) for x in a.q.split(",")]
        if len(a.q) != L.NUM_JOINTS:
            p.error(f"--q needs {L.NUM_JOINTS} values, got {len(a.q)}")
    if a.bad_crc_every < 0:
        p.error("--bad-crc-every must be >= 0")
    if a.rate <= 0:
        p.error("--rate must be > 0")
    return a


def make_state(args, G):
    """A LowState_ with the pose and deterministic non-zero values in every field
    that is not semantically meaningful (so a wrong layout on the peer's side shows
    up as CRC errors); wireless_remote stays zero (no buttons)."""
    motors = []
    for i in range(L.NUM_MOTORS):
        joint = i < L.NUM_JOINTS
        motors.append(G.MotorState_(
            mode=1 if joint else 0,
            q=args.q[i] if joint else 0.0,
            dq=0.0, ddq=0.0, tau_est=0.0,
            temperature=[30 + i, 31 + i] if joint else [0, 0],
            vol=48.5 if joint else 0.0,
            sensor=[i, 2 * i + 1] if joint else [0, 0],
            motorstate=0,
            reserve=[0, 0, 0, 0],
        ))
    imu = G.IMUState_(
        quaternion=[1.0, 0.0, 0.0, 0.0],
        gyroscope=[0.001, -0.002, 0.003],
        accelerometer=[0.0, 0.0, 9.81],
        rpy=[0.0, 0.0, 0.0],
        temperature=35,
    )
    return G.LowState_(
        version=[1, 0], mode_pr=args.mode_pr, mode_machine=args.mode_machine, tick=0,
        imu_state=imu, motor_state=motors, wireless_remote=[0] * 40, reserve=[0, 0, 0, 0], crc=0,
    )


class Recorder:
    def __init__(self, path):
        self.f = open(path, "w") if path else None
        self.lock = threading.Lock()
        self.counts = {"rt/lowcmd": 0, "rt/arm_sdk": 0}
        self.crc_bad = {"rt/lowcmd": 0, "rt/arm_sdk": 0}
        self.last_flush = time.monotonic()

    def add(self, topic, t, cmd, raw_crc_expected):
        ok = raw_crc_expected == cmd.crc
        self.counts[topic] += 1
        if not ok:
            self.crc_bad[topic] += 1
        if self.f is None:
            return
        m = cmd.motor_cmd
        rec = {
            "topic": topic,
            "t": t,
            "crc_ok": ok,
            "crc": cmd.crc,
            "crc_expected": raw_crc_expected,
            "mode_pr": cmd.mode_pr,
            "mode_machine": cmd.mode_machine,
            "mode": [m[i].mode for i in range(L.NUM_JOINTS)],
            "q": [m[i].q for i in range(L.NUM_JOINTS)],
            "dq": [m[i].dq for i in range(L.NUM_JOINTS)],
            "tau": [m[i].tau for i in range(L.NUM_JOINTS)],
            "kp": [m[i].kp for i in range(L.NUM_JOINTS)],
            "kd": [m[i].kd for i in range(L.NUM_JOINTS)],
            "motor29_q": m[29].q,
        }
        line = json.dumps(rec, separators=(",", ":")) + "\n"
        with self.lock:
            self.f.write(line)
            if t - self.last_flush > 0.25:
                self.f.flush()
                self.last_flush = t

    def close(self):
        if self.f is not None:
            with self.lock:
                self.f.flush()
                os.fsync(self.f.fileno())
                self.f.close()
                self.f = None


def make_fast_writer(writer, state, G):
    """write(tick, crc): publishes `state` with those two fields.  Python serialisation
    of LowState_ costs ~0.6 ms, so serialise once with cyclonedds and patch the tick and
    crc bytes of the CDR (found by serialising marker values; checked by deserialising),
    then hand the bytes to the same C call DataWriter.write uses.  Falls back to
    DataWriter.write if anything about that does not hold."""
    def slow(tick, crc):
        state.tick, state.crc = tick, crc
        writer.write(state)

    def state_ser(st, tick, crc):
        st.tick, st.crc = tick, crc
        out = st.serialize()
        st.tick, st.crc = 0, 0
        return out

    try:
        from cyclonedds._clayer import ddspy_write
        marks = (0x5A17C0DE, 0x3C2B1A09)
        state.tick, state.crc = marks
        ser = bytearray(state.serialize())
        ser = ser.ljust((len(ser) + 3) & ~3, b"\0")
        offs = []
        for m in marks:
            needle = m.to_bytes(4, "little")
            at = ser.find(needle)
            if at < 0 or ser.find(needle, at + 1) >= 0 or ser[:2] != b"\x00\x01":  # XCDR1 little-endian
                return slow
            offs.append(at)
        state.tick, state.crc = 0, 0
        t_off, c_off = offs
        ser[t_off:t_off + 4] = (12345).to_bytes(4, "little")
        ser[c_off:c_off + 4] = (67890).to_bytes(4, "little")
        back = G.LowState_.deserialize(bytes(ser))
        if (back.tick, back.crc) != (12345, 67890) or back.serialize() != state_ser(state, 12345, 67890):
            return slow
    except Exception:  # noqa: BLE001 (any surprise: take the plain path)
        return slow

    def fast(tick, crc):
        ser[t_off:t_off + 4] = tick.to_bytes(4, "little")
        ser[c_off:c_off + 4] = crc.to_bytes(4, "little")
        ret = ddspy_write(writer._ref, bytes(ser))
        if ret < 0:
            raise RuntimeError(f"dds write failed: {ret}")

    return fast


def main(argv=None):
    args = parse_args(argv)
    L.self_test()  # CRC check values from DDS.md

    from cyclonedds.core import ReadCondition, SampleState, ViewState, InstanceState, WaitSet
    from cyclonedds.domain import Domain, DomainParticipant
    from cyclonedds.pub import DataWriter
    from cyclonedds.qos import Policy, Qos
    from cyclonedds.sub import DataReader
    from cyclonedds.topic import Topic
    from cyclonedds.util import duration

    import g1_idl as G

    stop = threading.Event()

    def on_signal(signum, _frame):
        stop.set()

    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)

    def log(msg):
        if not args.quiet:
            print(f"standin: {msg}", file=sys.stderr, flush=True)

    domain = Domain(args.domain, G.lo_config(args.interface))
    dp = DomainParticipant(args.domain)
    t_state = Topic(dp, "rt/lowstate", G.LowState_)
    t_cmd = Topic(dp, "rt/lowcmd", G.LowCmd_)
    t_arm = Topic(dp, "rt/arm_sdk", G.LowCmd_)
    writer = DataWriter(dp, t_state, qos=Qos(
        Policy.Reliability.Reliable(duration(milliseconds=100)),
        Policy.History.KeepLast(1),
        Policy.Durability.Volatile,
    ))
    rqos = Qos(Policy.Reliability.BestEffort, Policy.History.KeepLast(256), Policy.Durability.Volatile)
    readers = {"rt/lowcmd": DataReader(dp, t_cmd, qos=rqos), "rt/arm_sdk": DataReader(dp, t_arm, qos=rqos)}

    recorder = Recorder(args.record)
    q32 = [L.f32(x) for x in args.q]

    def listen():
        ws = WaitSet(dp)
        conds = {}
        for topic, r in readers.items():
            c = ReadCondition(r, SampleState.Any | ViewState.Any | InstanceState.Any)
            ws.attach(c)
            conds[topic] = c
        while True:
            last_pass = stop.is_set()  # one more pass after the stop, to drain what arrived
            if not last_pass:
                ws.wait(duration(milliseconds=20))
            for topic, r in readers.items():
                while True:
                    samples = r.take(N=64)
                    if not samples:
                        break
                    t = time.monotonic()
                    for s in samples:
                        if not isinstance(s, G.LowCmd_):
                            continue  # invalid sample (e.g. writer gone)
                        recorder.add(topic, t, s, L.low_cmd_crc(G.low_cmd_bytes(s)))
            if last_pass:
                return

    listen_errors = []

    def listen_guarded():
        try:
            listen()
        except BaseException:  # noqa: BLE001 (reported, and the exit status says so)
            import traceback
            listen_errors.append(traceback.format_exc())
            print(f"standin: listener failed:\n{listen_errors[-1]}", file=sys.stderr, flush=True)

    listener = threading.Thread(target=listen_guarded, name="standin-listen", daemon=True)
    listener.start()

    if args.ready_file:
        tmp = args.ready_file + ".tmp"
        with open(tmp, "w") as f:
            json.dump({"pid": os.getpid(), "domain": args.domain, "interface": args.interface,
                       "q": q32, "mode_machine": args.mode_machine, "rate_hz": args.rate}, f)
        os.replace(tmp, args.ready_file)
    log(f"ready on domain {args.domain} via {args.interface}: rt/lowstate at {args.rate:g} Hz")

    state = make_state(args, G)
    template = bytearray(G.low_state_bytes(state))
    fast_write = make_fast_writer(writer, state, G)
    period = 1.0 / args.rate
    t0 = time.monotonic()
    next_t = t0
    sent = bad_sent = 0
    tick = 0
    publishing = True
    while not stop.is_set():
        now = time.monotonic()
        if args.seconds is not None and now - t0 >= args.seconds:
            break
        if publishing and args.stop_after is not None and now - t0 >= args.stop_after:
            publishing = False
            log(f"stopped publishing rt/lowstate after {sent} messages; still listening")
        if not publishing:
            stop.wait(0.02)
            continue
        tick += 2  # ms, as the robot's 2 ms loop
        L.struct.pack_into("<I", template, 12, tick)
        crc = L.low_state_crc(template)
        sent += 1
        if args.bad_crc_every and sent % args.bad_crc_every == 0:
            crc ^= 0xDEADBEEF
            bad_sent += 1
        fast_write(tick, crc)
        next_t += period
        delay = next_t - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        elif delay < -0.05:
            next_t = time.monotonic()  # fell far behind: do not burst

    elapsed = time.monotonic() - t0
    stop.set()
    listener.join(timeout=2.0)
    recorder.close()
    summary = {
        "lowstate_sent": sent, "lowstate_bad_crc_sent": bad_sent, "seconds": round(elapsed, 3),
        "lowcmd": recorder.counts["rt/lowcmd"], "lowcmd_crc_bad": recorder.crc_bad["rt/lowcmd"],
        "arm_sdk": recorder.counts["rt/arm_sdk"], "arm_sdk_crc_bad": recorder.crc_bad["rt/arm_sdk"],
    }
    print(json.dumps(summary), flush=True)
    log(f"done: {summary}")
    del writer, readers, domain, dp
    if listen_errors or listener.is_alive():
        print("standin: the command listener failed or hung; records are incomplete", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
