#!/usr/bin/env python3
"""A tiny fake controller for checking the stand-in itself (runs under .venv-dds).

Reads rt/lowstate for --listen seconds (checking each CRC), then publishes
--good damping commands on rt/lowcmd with a correct CRC (q = the measured q,
mode_machine echoed), --bad ones with a wrong CRC, and --arm arm_sdk commands
(motor_cmd[29].q = 1).  Prints a JSON summary on stdout.  Exit 1 if no
rt/lowstate arrived."""

import argparse
import json
import os
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import g1_layout as L  # noqa: E402


def main():
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--domain", type=int, required=True)
    p.add_argument("--interface", default="lo")
    p.add_argument("--listen", type=float, default=1.0)
    p.add_argument("--good", type=int, default=5)
    p.add_argument("--bad", type=int, default=1)
    p.add_argument("--arm", type=int, default=2)
    p.add_argument("--kd", type=float, default=3.0)
    a = p.parse_args()

    from cyclonedds.core import Listener
    from cyclonedds.domain import Domain, DomainParticipant
    from cyclonedds.pub import DataWriter
    from cyclonedds.qos import Policy, Qos
    from cyclonedds.sub import DataReader
    from cyclonedds.topic import Topic
    from cyclonedds.util import duration

    import g1_idl as G

    domain = Domain(a.domain, G.lo_config(a.interface))
    dp = DomainParticipant(a.domain)
    reader = DataReader(dp, Topic(dp, "rt/lowstate", G.LowState_),
                        qos=Qos(Policy.Reliability.BestEffort, Policy.History.KeepLast(1000)))
    wqos = Qos(Policy.Reliability.BestEffort, Policy.History.KeepLast(1))
    matched = {}

    def on_matched(name):
        # The callback may run before the Python writer object exists, so key by topic.
        def cb(_writer, status):
            matched[name] = status.current_count
        return cb

    w_cmd = DataWriter(dp, Topic(dp, "rt/lowcmd", G.LowCmd_), qos=wqos,
                       listener=Listener(on_publication_matched=on_matched("rt/lowcmd")))
    w_arm = DataWriter(dp, Topic(dp, "rt/arm_sdk", G.LowCmd_), qos=wqos,
                       listener=Listener(on_publication_matched=on_matched("rt/arm_sdk")))

    n = ok = 0
    last = None
    ticks = []
    t_first = None
    deadline = time.monotonic() + a.listen
    while time.monotonic() < deadline:
        for s in reader.take(N=1000):
            if not isinstance(s, G.LowState_):
                continue
            if t_first is None:
                t_first = time.monotonic()
            n += 1
            if L.low_state_crc(G.low_state_bytes(s)) == s.crc:
                ok += 1
            last = s
            ticks.append(s.tick)
        time.sleep(0.01)
    out = {"lowstate": n, "lowstate_crc_ok": ok, "lowstate_crc_bad": n - ok,
           "ticks_increasing": all(b > a_ for a_, b in zip(ticks, ticks[1:]))}
    if last is None:
        print(json.dumps(out))
        print(f"no rt/lowstate on domain {a.domain} via {a.interface}", file=sys.stderr)
        return 1
    out.update(mode_machine=last.mode_machine, mode_pr=last.mode_pr,
               q=[last.motor_state[i].q for i in range(29)], imu_quat_wxyz=list(last.imu_state.quaternion),
               rate_hz=round(n / max(1e-9, time.monotonic() - t_first), 1))

    # Wait until the stand-in's readers are matched before sending.
    t_match = time.monotonic() + 5
    while time.monotonic() < t_match:
        if matched.get("rt/lowcmd", 0) > 0 and matched.get("rt/arm_sdk", 0) > 0:
            break
        time.sleep(0.01)

    def cmd(bad=False, arm=False, seq=0):
        c = G.zero_low_cmd()
        c.mode_pr = 0
        c.mode_machine = last.mode_machine
        for i in range(29):
            m = c.motor_cmd[i]
            m.mode, m.q, m.dq, m.tau, m.kp, m.kd = 1, last.motor_state[i].q, 0.0, 0.0, 0.0, a.kd
        if arm:
            c.motor_cmd[29].q = 1.0
        c.reserve = [seq, 0, 0, 0]  # makes every message distinct
        c.crc = L.low_cmd_crc(G.low_cmd_bytes(c))
        if bad:
            c.crc ^= 0x1
        return c

    seq = 0
    for _ in range(a.good):
        seq += 1
        w_cmd.write(cmd(seq=seq))
        time.sleep(0.01)
    for _ in range(a.bad):
        seq += 1
        w_cmd.write(cmd(bad=True, seq=seq))
        time.sleep(0.01)
    for _ in range(a.arm):
        seq += 1
        w_arm.write(cmd(arm=True, seq=seq))
        time.sleep(0.01)
    time.sleep(0.2)  # let best-effort samples drain before the writers go
    out.update(matched_before_send=matched.get("rt/lowcmd", 0) > 0 and matched.get("rt/arm_sdk", 0) > 0)
    out.update(sent_good=a.good, sent_bad=a.bad, sent_arm=a.arm)
    print(json.dumps(out))
    del w_cmd, w_arm, reader, dp, domain
    return 0


if __name__ == "__main__":
    sys.exit(main())
