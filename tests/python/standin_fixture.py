"""pytest helpers around the stand-in G1 robot (tests/python/g1_standin/standin.py).

The stand-in runs under its own venv, .venv-dds (Python 3.10 + PyPI
cyclonedds==0.10.2, made by scripts/dds-env), as a subprocess; this module runs
under the project's main .venv and imports no DDS code.

    from standin_fixture import StandIn, dds_domain  # noqa: F401 (dds_domain is a fixture)

    def test_something(dds_domain):
        with StandIn(dds_domain, extra_args=["--bad-crc-every", "10"]) as robot:
            ...  # run `hitter g1 ... --domain {dds_domain} --interface lo`
        robot.records   # every rt/lowcmd / rt/arm_sdk message it received (dicts)
        robot.lowcmd    # only the rt/lowcmd ones
        robot.summary   # its exit summary (lowstate_sent, lowstate_bad_crc_sent, ...)
        robot.q         # the joint angles it publishes, as float32 values

Without .venv-dds the test is skipped (with a message naming scripts/dds-env),
unless HITTER_REQUIRE_DDS=1, where it fails.
"""

import fcntl
import json
import os
import pathlib
import shutil
import signal
import subprocess
import sys
import tempfile
import time

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]
STANDIN_DIR = ROOT / "tests" / "python" / "g1_standin"
STANDIN = STANDIN_DIR / "standin.py"
FAKE_CONTROLLER = STANDIN_DIR / "fake_controller.py"

sys.path.insert(0, str(STANDIN_DIR))
import g1_layout  # noqa: E402  (pure Python: layouts, CRC, standing pose)

# Domains handed out to tests: 40..229 (0 is the robot's, 1 Unitree's simulator; Cyclone's
# port mapping 7400 + 250 * domain + ... allows at most 232).
DOMAIN_MIN, DOMAIN_MAX = 40, 229


def dds_python() -> pathlib.Path:
    """The .venv-dds python; skips the test (fails with HITTER_REQUIRE_DDS=1) when absent."""
    p = pathlib.Path(os.environ.get("HITTER_DDS_PYTHON") or ROOT / ".venv-dds" / "bin" / "python")
    if p.exists():
        return p
    msg = f"{p} not found: run scripts/dds-env (Python 3.10 venv with cyclonedds==0.10.2 for the G1 stand-in)"
    if os.environ.get("HITTER_REQUIRE_DDS") == "1":
        pytest.fail("HITTER_REQUIRE_DDS=1 but " + msg)
    pytest.skip(msg)


class DomainAllocator:
    """Unique DDS domain ids, also across concurrent pytest processes on this machine:
    each id is claimed by an flock on /tmp/hitter-dds-domain-<id>.lock for as long as
    the test holds it."""

    def __init__(self, lo=DOMAIN_MIN, hi=DOMAIN_MAX):
        self.lo, self.hi = lo, hi
        self.next = lo + (os.getpid() % (hi - lo + 1))

    def claim(self):
        n = self.hi - self.lo + 1
        for _ in range(n):
            d = self.next
            self.next = self.lo + (d - self.lo + 1) % n
            f = open(os.path.join(tempfile.gettempdir(), f"hitter-dds-domain-{d}.lock"), "w")
            try:
                fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                f.close()
                continue
            return d, f
        raise RuntimeError(f"no free DDS domain in {self.lo}..{self.hi}")


_allocator = DomainAllocator()


@pytest.fixture
def dds_domain():
    """A DDS domain id no other test (in this or another pytest process) uses meanwhile."""
    d, lock = _allocator.claim()
    try:
        yield d
    finally:
        lock.close()


class StandIn:
    """Context manager: starts the stand-in on `domain` (interface lo), waits for its
    ready file, and on exit stops it (SIGTERM) and parses its records.

    seconds: passed as --seconds (a safety cap so a stray process never lingers; the
      context exit stops it earlier). extra_args: more standin.py options, e.g.
      ["--bad-crc-every", "10"], ["--q", "0.1,..."], ["--stop-after", "0.5"].
    """

    def __init__(self, domain, seconds=120.0, extra_args=(), interface="lo", ready_timeout=60.0,
                 stop_timeout=20.0, workdir=None):
        self.domain = domain
        self.seconds = seconds
        self.extra_args = [str(a) for a in extra_args]
        self.interface = interface
        self.ready_timeout = ready_timeout
        self.stop_timeout = stop_timeout
        self._own_workdir = workdir is None
        self.workdir = pathlib.Path(workdir) if workdir else None
        self.proc = None
        self.ready = None
        self.records = None
        self.summary = None
        self.returncode = None
        self.stderr = ""

    # -- paths
    @property
    def record_file(self):
        return self.workdir / "record.jsonl"

    @property
    def ready_file(self):
        return self.workdir / "ready.json"

    @property
    def q(self):
        """The published joint angles (SDK order) as float32 values."""
        return self.ready["q"] if self.ready else None

    @property
    def mode_machine(self):
        return self.ready["mode_machine"] if self.ready else None

    @property
    def lowcmd(self):
        return [r for r in self.records or [] if r["topic"] == "rt/lowcmd"]

    @property
    def arm_sdk(self):
        return [r for r in self.records or [] if r["topic"] == "rt/arm_sdk"]

    def command(self):
        cmd = [str(dds_python()), str(STANDIN), "--domain", str(self.domain), "--interface", self.interface,
               "--record", str(self.record_file), "--ready-file", str(self.ready_file)]
        if self.seconds is not None:
            cmd += ["--seconds", str(self.seconds)]
        return cmd + self.extra_args

    def start(self):
        python = dds_python()  # skip/fail before creating anything
        del python
        if self.workdir is None:
            self.workdir = pathlib.Path(tempfile.mkdtemp(prefix=f"hitter-standin-{self.domain}-"))
        self.workdir.mkdir(parents=True, exist_ok=True)
        self._out = open(self.workdir / "stdout.txt", "w")
        self._err = open(self.workdir / "stderr.txt", "w")
        self.proc = subprocess.Popen(self.command(), stdout=self._out, stderr=self._err, cwd=ROOT)
        deadline = time.monotonic() + self.ready_timeout
        while not self.ready_file.exists():
            if self.proc.poll() is not None:
                self._collect()
                raise AssertionError(f"stand-in exited early ({self.proc.returncode}):\n{self.stderr}")
            if time.monotonic() > deadline:
                self._stop_process()
                self._collect()
                raise AssertionError(f"stand-in not ready after {self.ready_timeout} s:\n{self.stderr}")
            time.sleep(0.02)
        self.ready = json.loads(self.ready_file.read_text())
        return self

    def wait(self, timeout=None):
        """Wait for the stand-in to end by itself (after --seconds), then collect."""
        self.proc.wait(timeout=timeout)
        return self.stop()

    def stop(self):
        """Stop the stand-in (if still running) and return the parsed records."""
        if self.proc is not None and self.records is None:
            self._stop_process()
            self._collect()
        return self.records

    def _stop_process(self):
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(timeout=self.stop_timeout)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self.returncode = self.proc.returncode

    def _collect(self):
        self.returncode = self.proc.returncode
        for f in (self._out, self._err):
            f.close()
        self.stderr = (self.workdir / "stderr.txt").read_text()
        out = (self.workdir / "stdout.txt").read_text().strip().splitlines()
        self.summary = json.loads(out[-1]) if out else None
        self.records = []
        if self.record_file.exists():
            for line in self.record_file.read_text().splitlines():
                try:
                    self.records.append(json.loads(line))
                except json.JSONDecodeError:
                    pass  # a last line cut short by a kill
        if self._own_workdir:
            shutil.rmtree(self.workdir, ignore_errors=True)

    def __enter__(self):
        return self.start()

    def __exit__(self, exc_type, exc, tb):
        self.stop()
        if exc_type is None and self.returncode != 0:
            raise AssertionError(f"stand-in exited with {self.returncode}:\n{self.stderr}")
        return False


def f32(x):
    return g1_layout.f32(x)
