"""Shared fixtures: the shipped data, the CLI binary, and models trained by the CLI once."""

import json
import os
import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
DATA = ROOT / "data"
# Small PHMMs keep the suite quick; parity does not depend on the size.
PHMM_STATES = "6"
TASK = "peg_in_hole"


def cli_path() -> Path:
    env = os.environ.get("ACTIONSPOT_BIN")
    if env:
        return Path(env)
    for profile in ("release", "debug"):
        p = ROOT / "target" / profile / "actionspot"
        if p.exists():
            return p
    pytest.fail("no actionspot binary: build it (cargo build) or set ACTIONSPOT_BIN")


def run_cli(*args, ok=True):
    """Run the CLI; returns (stdout, stderr, exit code)."""
    p = subprocess.run(
        [str(cli_path()), *map(str, args)], capture_output=True, text=True, timeout=900
    )
    if ok and p.returncode != 0:
        raise AssertionError(f"actionspot {' '.join(map(str, args))}: {p.stderr}")
    return p.stdout, p.stderr, p.returncode


def cli_json(*args):
    out, _, _ = run_cli(*args, "--json")
    return json.loads(out)


@pytest.fixture(scope="session")
def cli_models(tmp_path_factory):
    """peg_in_hole models trained by `actionspot train` on the shipped data."""
    out = tmp_path_factory.mktemp("models")
    run_cli(
        "train", DATA, "--out", out, "--task", TASK,
        "--phmm-states", PHMM_STATES, "--backend", "cpu",
    )
    return out


def task_recordings():
    """The shipped peg_in_hole recordings, by path."""
    return sorted((DATA / TASK).glob("*.csv"))


@pytest.fixture(scope="session")
def open_world_models(tmp_path_factory):
    """Models of two tasks trained together by `actionspot train` (so with open-world
    calibration, whose verifier rejects windows), on six recordings of each to keep it quick."""
    root = tmp_path_factory.mktemp("two_tasks")
    tasks = ("peg_in_hole", "box_opening")
    for t in tasks:
        # Copied, not linked: dataset walks do not follow links to directories.
        shutil.copytree(DATA / t, root / t)
    listing = root / "recordings.txt"
    listing.write_text("".join(f"{t}/rec_{i:03}\n" for t in tasks for i in range(6)))
    out = tmp_path_factory.mktemp("two_task_models")
    run_cli(
        "train", root, "--out", out / "m", "--recordings", listing,
        "--phmm-states", PHMM_STATES, "--backend", "cpu",
    )
    return out / "m"
