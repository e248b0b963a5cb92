"""Shared test helpers: the repository paths and the `dfinenet` binary that makes sim data."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

TRAIN = Path(__file__).resolve().parents[1]
REPO = TRAIN.parent
sys.path.insert(0, str(TRAIN))


def dfinenet_binary() -> Path:
    """The CLI built by `cargo build --workspace` (CI builds it before pytest); the dev
    profile first, since that is the one the test command has just rebuilt."""
    from dfinenet_train.evaluate import find_dfinenet

    return find_dfinenet(("debug", "release"))


def simulate(out: Path, frames: int, seed: int, scene: str = "room", extra: list[str] | None = None) -> Path:
    cmd = [str(dfinenet_binary()), "sim", "--out", str(out), "--frames", str(frames), "--seed", str(seed), "--scene", scene,
           "--intrinsics", "320,240,260,260,159.5,119.5", "--sensor", "paper,stereo", *(extra or [])]
    subprocess.run(cmd, check=True, capture_output=True)
    return out


@pytest.fixture(scope="session")
def sim_sequence(tmp_path_factory) -> Path:
    """A short simulated room sequence at the real-time model's resolution (320×240)."""
    return simulate(tmp_path_factory.mktemp("sim") / "room", frames=12, seed=3)


@pytest.fixture(scope="session")
def clean_sim_sequence(tmp_path_factory) -> Path:
    """The same without exposure changes, vignetting or sensor noise: exact Lambertian images."""
    return simulate(tmp_path_factory.mktemp("sim") / "room_clean", frames=8, seed=3, extra=["--clean"])
