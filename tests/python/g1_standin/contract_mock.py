#!/usr/bin/env python3
"""A throwaway Python mock of the `hitter g1 check|damp` contract, only for checking
tests/python/test_g1_dds.py itself (not a reference for the Rust side's internals):

    HITTER_BIN=tests/python/g1_standin/contract_mock.py .venv/bin/python -m pytest tests/python/test_g1_dds.py

MOCK_BUG=crc|kp|order plants a bug (wrong command CRC, kp != 0, joints reversed in
`check`); the matching tests must then fail.  Re-executes itself under .venv-dds."""

import argparse
import json
import os
import pathlib
import sys
import time

HERE = pathlib.Path(__file__).resolve().parent
try:
    import cyclonedds  # noqa: F401
except ImportError:
    py = HERE.parents[2] / ".venv-dds" / "bin" / "python"
    os.execv(str(py), [str(py), __file__, *sys.argv[1:]])

sys.path.insert(0, str(HERE))
import g1_layout as L  # noqa: E402

BUG = os.environ.get("MOCK_BUG", "")


def main():
    p = argparse.ArgumentParser(prog="hitter")
    sp = p.add_subparsers(dest="cmd", required=True)
    g1 = sp.add_parser("g1").add_subparsers(dest="sub", required=True)
    for name in ("check", "damp"):
        s = g1.add_parser(name)
        s.add_argument("--domain", type=int, default=0)
        s.add_argument("--interface", default="lo")
        s.add_argument("--seconds", type=float, default=1.0)
        s.add_argument("--json", action="store_true")
    a = p.parse_args()

    from cyclonedds.domain import Domain, DomainParticipant
    from cyclonedds.pub import DataWriter
    from cyclonedds.qos import Policy, Qos
    from cyclonedds.sub import DataReader
    from cyclonedds.topic import Topic

    import g1_idl as G

    dom = Domain(a.domain, G.lo_config(a.interface))  # noqa: F841 (keeps the domain's config alive)
    dp = DomainParticipant(a.domain)
    r = DataReader(dp, Topic(dp, "rt/lowstate", G.LowState_),
                   qos=Qos(Policy.Reliability.BestEffort, Policy.History.KeepLast(1000)))
    w = None
    if a.sub == "damp":
        w = DataWriter(dp, Topic(dp, "rt/lowcmd", G.LowCmd_), qos=Qos(Policy.Reliability.BestEffort))

    def crc_ok(s):
        return L.low_state_crc(G.low_state_bytes(s)) == s.crc

    t0 = time.monotonic()
    last = None
    n = errs = 0
    while last is None and time.monotonic() - t0 < 1.0:
        for s in r.take(N=100):
            if isinstance(s, G.LowState_):
                n += 1
                if crc_ok(s):
                    last = s
                else:
                    errs += 1
        time.sleep(0.002)
    if last is None:
        print(f"error: no rt/lowstate on domain {a.domain} via {a.interface}", file=sys.stderr)
        return 1
    t1 = time.monotonic()
    nxt = t1
    while time.monotonic() - t1 < a.seconds:
        for s in r.take(N=100):
            if not isinstance(s, G.LowState_):
                continue
            n += 1
            if crc_ok(s):
                last = s
            else:
                errs += 1
        if w is not None:
            c = G.zero_low_cmd()
            c.mode_machine = last.mode_machine
            for i in range(29):
                m = c.motor_cmd[i]
                m.mode, m.q, m.kd = 1, last.motor_state[i].q, 3.0
                m.kp = 1.0 if BUG == "kp" else 0.0
            c.crc = L.low_cmd_crc(G.low_cmd_bytes(c)) ^ (1 if BUG == "crc" else 0)
            w.write(c)
        nxt += 0.002
        time.sleep(max(0.0, nxt - time.monotonic()))
    if a.sub == "check":
        idx = list(range(29))[::-1] if BUG == "order" else list(range(29))
        print(json.dumps({
            "messages": n, "rate_hz": n / (time.monotonic() - t1), "crc_errors": errs,
            "mode_machine": last.mode_machine, "q": [last.motor_state[i].q for i in idx],
            "imu_quat_wxyz": list(last.imu_state.quaternion)}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
