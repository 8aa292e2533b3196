import os
import pathlib
import subprocess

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
    import socket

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
