"""`asp.train` is `actionspot train`: both call the library's `train_run::train_dataset`, so a
dataset of several tasks trains to the same model files, the open-world calibration included,
and joint decoding runs on the models Python trained."""

import inspect
import json
import re
import shutil

import pytest

import actionspot as asp
from conftest import PHMM_STATES, cli_json, run_cli

TASKS = ("peg_in_hole", "box_opening")
# The Detection fields the CLI's JSON omits where they have no value.
ABSENT = {"channel_score": None, "confidence": None, "decided": None, "decided_s": None}


@pytest.fixture(scope="module")
def two_tasks(tmp_path_factory):
    """A small synthetic dataset: `actionspot synth` with another seed than data/'s, four
    recordings of each of two tasks."""
    gen = tmp_path_factory.mktemp("synth") / "all"
    run_cli("synth", "--seed", "5", "--out", gen)
    root = tmp_path_factory.mktemp("two_tasks_synth")
    for t in TASKS:
        (root / t).mkdir()
        for p in sorted((gen / t).glob("*.csv"))[:4]:
            shutil.copy(p, root / t / p.name)
    return root


def files(d):
    return {p.relative_to(d).as_posix(): p.read_bytes() for p in sorted(d.rglob("*.json"))}


def test_train_of_several_tasks_equals_cli_files_with_open_world(two_tasks, tmp_path):
    out = tmp_path / "m"
    run_cli("train", two_tasks, "--out", out, "--phmm-states", PHMM_STATES, "--backend", "cpu")
    models = asp.train(dataset=two_tasks, phmm_states=int(PHMM_STATES))
    assert {m.task for m in models} == set(TASKS)
    for m in models:
        assert json.loads(m.to_json())["calibration"]["open_world"] is not None, m.rel_path()
    assert {m.rel_path(): m.to_json().encode() for m in models} == files(out)

    # Joint decoding on the models Python trained: what the CLI finds with its own files.
    rec = sorted((two_tasks / TASKS[0]).glob("*.csv"))[-1]
    want = cli_json("extract", "--models", out, rec, "--backend", "cpu", "--method", "joint")
    got = asp.extract(models, rec, "joint")
    assert want["actions"], "the CLI found nothing: the comparison would be empty"
    assert [d.as_dict() for d in got] == [{**ABSENT, **w} for w in want["actions"]]


def test_one_task_and_phase_equal_cli(two_tasks, tmp_path):
    """One task: no open-world step, as the CLI; `phase="dtw"` is `train --phase dtw`."""
    out = tmp_path / "m"
    run_cli("train", two_tasks, "--out", out, "--task", TASKS[0], "--phase", "dtw",
            "--phmm-states", PHMM_STATES, "--backend", "cpu")
    models = asp.train(two_tasks, task=TASKS[0], phase="dtw", phmm_states=int(PHMM_STATES))
    assert {m.rel_path(): m.to_json().encode() for m in models} == files(out)
    assert all("open_world" not in json.loads(m.to_json())["calibration"] for m in models)
    uniform = asp.train(two_tasks, task=TASKS[0], phmm_states=int(PHMM_STATES))
    assert [m.to_json() for m in uniform] != [m.to_json() for m in models]
    with pytest.raises(ValueError, match="unknown phase mapping"):
        asp.train(two_tasks, task=TASKS[0], phase="sideways")


def test_phase_default_is_the_clis():
    """`phase`'s default is `PhaseMode`'s, the `[default: ...]` of `train --phase`."""
    text = run_cli("train", "--help")[0]
    m = re.search(r"\[default: (\w+)\]", text[text.index("--phase"):])
    assert m, "train --phase: no default in --help"
    assert asp._D["phase"] == m.group(1)
    assert inspect.signature(asp.train).parameters["phase"].default == asp._D["phase"]
