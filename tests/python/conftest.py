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
