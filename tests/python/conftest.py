import os
import pathlib
import signal
import socket
import subprocess
import threading
import time

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]


def hitter_bin() -> pathlib.Path:
    """The `hitter` binary: $HITTER_BIN, else target/{debug,release}/hitter (built by cargo test)."""
    if os.environ.get("HITTER_BIN"):
        return pathlib.Path(os.environ["HITTER_BIN"])
    target = pathlib.Path(os.environ.get("CARGO_TARGET_DIR", ROOT / "target"))
    for profile in ("debug", "release"):
        p = target / profile / "hitter"
        if p.exists():
            return p
    pytest.fail("no hitter binary: run `cargo build -p hitter` (or set HITTER_BIN)")


@pytest.fixture
def hitter():
    binary = hitter_bin()

    def run(*args, check=True):
        proc = subprocess.run([str(binary), *map(str, args)], capture_output=True, text=True)
        if check and proc.returncode != 0:
            raise AssertionError(f"hitter {' '.join(map(str, args))} failed ({proc.returncode}):\n{proc.stdout}\n{proc.stderr}")
        return proc

    return run


def policy_path() -> pathlib.Path:
    if os.environ.get("HITTER_LOCOMOTION_POLICY"):
        return pathlib.Path(os.environ["HITTER_LOCOMOTION_POLICY"])
    cache = os.environ.get("HITTER_CACHE") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.expanduser("~/.cache"), "hitter"
    )
    return pathlib.Path(cache) / "holosoma-inference-0.1.3" / "ppo_g1_29dof.onnx"


@pytest.fixture
def policy():
    p = policy_path()
    if not p.is_file():
        if os.environ.get("HITTER_REQUIRE_POLICY") == "1":
            pytest.fail(f"HITTER_REQUIRE_POLICY=1 but {p} is missing (scripts/fetch-policy fetches it)")
        pytest.skip(f"{p} not found: run scripts/fetch-policy")
    return p


def free_port_pair() -> int:
    """A UDP port P with P and P+1 free on 127.0.0.1 (NatNet's command and data ports)."""
    for _ in range(50):
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as a:
            a.bind(("127.0.0.1", 0))
            port = a.getsockname()[1]
            if port >= 65535:
                continue
            try:
                with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as b:
                    b.bind(("127.0.0.1", port + 1))
                    return port
            except OSError:
                continue
    raise RuntimeError("no free port pair on 127.0.0.1")


class Proc:
    """A hitter process (`args` after the binary) whose stderr lines are
    collected by a thread as they come, so tests wait on a line appearing."""

    def __init__(self, args, env=None):
        self.p = subprocess.Popen([str(hitter_bin()), *map(str, args)], env=env, text=True,
                                  stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                                  stderr=subprocess.PIPE)
        self.lines = []
        self._cond = threading.Condition()
        self._eof = False
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self):
        for line in self.p.stderr:
            with self._cond:
                self.lines.append(line.rstrip("\n"))
                self._cond.notify_all()
        with self._cond:
            self._eof = True
            self._cond.notify_all()

    def stderr(self):
        with self._cond:
            return "\n".join(self.lines)

    def wait_for(self, text, deadline=60.0):
        """Waits until a stderr line contains `text`; returns it."""
        end = time.monotonic() + deadline
        with self._cond:
            while True:
                for line in self.lines:
                    if text in line:
                        return line
                left = end - time.monotonic()
                if self._eof or left <= 0:
                    break
                self._cond.wait(left)
        raise AssertionError(f"no stderr line with {text!r} within {deadline} s (exit code "
                             f"{self.p.poll()}); stderr so far:\n{self.stderr()}")

    def finish(self, timeout=60.0):
        """Waits for the exit; returns (code, stdout, every stderr line)."""
        # stdout read by a thread: a process that never ends fails by the
        # timeout instead of blocking the test.
        result = {}
        reader = threading.Thread(target=lambda: result.setdefault("out", self.p.stdout.read()),
                                  daemon=True)
        reader.start()
        self.p.wait(timeout=timeout)
        reader.join(timeout=timeout)
        with self._cond:
            self._cond.wait_for(lambda: self._eof, timeout=timeout)
            lines = list(self.lines)
        return self.p.returncode, result.get("out", ""), lines

    def interrupt(self, deadline=60.0):
        """SIGINT, then waits for the exit; kills after `deadline`. Returns (code, killed)."""
        if self.p.poll() is None:
            self.p.send_signal(signal.SIGINT)
        try:
            return self.p.wait(timeout=deadline), False
        except subprocess.TimeoutExpired:
            self.p.kill()
            return self.p.wait(), True

    def stop(self):
        if self.p.poll() is None:
            self.p.kill()
            self.p.wait()
