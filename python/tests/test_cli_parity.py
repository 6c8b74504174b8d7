"""The Python package gives what the CLI gives, on the shipped data (data/): same models, same
detections for every method, same search/score/evaluate JSON, same error messages."""

import json
import shutil
import threading
import time

import numpy as np
import pytest

import actionspot as asp
from conftest import DATA, PHMM_STATES, TASK, cli_json, run_cli, task_recordings


def model_files(d):
    return {p.relative_to(d).as_posix(): p.read_text() for p in sorted(d.rglob("*.json"))}


def test_train_from_dataset_equals_cli(cli_models):
    models = asp.train(DATA, task=TASK, phmm_states=int(PHMM_STATES))
    assert len(models) >= 2
    mine = {m.rel_path(): m.to_json() for m in models}
    assert mine == model_files(cli_models)


def test_train_from_arrays_equals_cli(cli_models):
    """No paths: recordings built from numpy arrays train the same models as the CLI."""
    recs = []
    for p in task_recordings():
        r = asp.Recording.load(p)
        recs.append((p.stem, asp.Recording(np.array(r.t), r.events.astype(int), r.xyz, r.labels)))
    models = asp.train(recordings=recs, task=TASK, phmm_states=int(PHMM_STATES))
    assert {m.rel_path(): m.to_json() for m in models} == model_files(cli_models)


def test_models_round_trip_json(cli_models, tmp_path):
    models = asp.load_models(cli_models)
    again = [asp.Model.from_json(m.to_json()) for m in models]
    assert [m.to_json() for m in again] == [m.to_json() for m in models]
    asp.save_models(again, tmp_path)
    assert model_files(tmp_path) == model_files(cli_models)


# The Detection fields the CLI's JSON omits where they have no value.
ABSENT = {"channel_score": None, "confidence": None, "decided": None, "decided_s": None}

CLI_METHOD = {
    "paper": ["--mode", "paper"],
    "paper_mean": ["--mode", "paper", "--ranking", "mean"],
    "diverse": ["--mode", "diverse"],
    "combined": ["--mode", "combined"],
    "all": ["--all"],
    "decode": ["--task", TASK],
}


@pytest.mark.parametrize("method", sorted(CLI_METHOD))
def test_extract_equals_cli(cli_models, method):
    rec_path = task_recordings()[-1]
    want = cli_json("extract", "--models", cli_models, rec_path, "--backend", "cpu",
                    *CLI_METHOD[method])["actions"]
    models = asp.load_models(cli_models)
    task = TASK if method == "decode" else None
    got = asp.extract(models, asp.Recording.load(rec_path), method, task=task)
    assert want, "the CLI found nothing: the comparison would be empty"
    # The CLI omits `channel_score` for models without event channels and `confidence` but
    # for joint decoding; the dataclass has None (and `decided`, `decided_s` are a Stream's).
    assert [d.as_dict() for d in got] == [{**ABSENT, **w} for w in want]
    # A recording from arrays gives the same detections as the file.
    r = asp.Recording.load(rec_path)
    from_arrays = asp.Recording(r.t, r.events, r.xyz)
    assert asp.extract(models, from_arrays, method, task=task) == got


@pytest.mark.parametrize("adapt", ["both", "shift"])
def test_extract_adapt_equals_cli(cli_models, adapt):
    """`adapt=` is `extract --adapt`: the first pass, the estimate and the second pass."""
    rec_path = task_recordings()[-1]
    flag = "--adapt" if adapt == "both" else f"--adapt={adapt}"
    want = cli_json("extract", "--models", cli_models, "--backend", "cpu", "--all", flag,
                    rec_path)["actions"]
    models = asp.load_models(cli_models)
    got = asp.extract(models, rec_path, "all", adapt=True if adapt == "both" else adapt)
    assert want, "the CLI found nothing: the comparison would be empty"
    assert [d.as_dict() for d in got] == [{**ABSENT, **w} for w in want]
    with pytest.raises(ValueError, match="expected both, shift or tempo"):
        asp.extract(models, rec_path, "all", adapt="sideways")


def test_search_and_score_equal_cli(cli_models):
    rec_path = task_recordings()[0]
    model_path = sorted(cli_models.rglob("*.json"))[0]
    model = asp.load_models(model_path)[0]
    want = cli_json("search", "--model", model_path, rec_path, "--top", "12", "--backend", "cpu")
    got = asp.search(model, rec_path, k=12)
    assert [vars(c) for c in got] == want["candidates"]
    c = got[0]
    want = cli_json("score", "--model", model_path, rec_path, "--from", c.start, "--to", c.end)
    assert asp.score(model, rec_path, c.start, c.end) == want


def test_evaluate_equals_cli(tmp_path):
    # One task keeps it short; the protocol is the CLI's.
    # A copy: dataset walks do not follow links to directories (docs/hostile.md).
    shutil.copytree(DATA / TASK, tmp_path / TASK)
    args = dict(phmm_states=int(PHMM_STATES), mode="paper")
    want = cli_json("evaluate", tmp_path, "--phmm-states", PHMM_STATES, "--mode", "paper",
                    "--backend", "cpu")
    assert asp.evaluate(tmp_path, **args) == want


def cli_error(*args):
    _, err, code = run_cli(*args, ok=False)
    assert code == 2
    line = err.strip().splitlines()[-1]
    assert line.startswith("error: ")
    return line[len("error: "):]


def test_bad_input_raises_value_error_with_the_cli_message(cli_models, tmp_path):
    bad = tmp_path / "bad.csv"
    bad.write_text("t,event,x,y,z\n0,0,1,1,1\n0.1,2,1,1,1\n")
    want = cli_error("extract", "--models", cli_models, bad)
    with pytest.raises(ValueError) as e:
        asp.extract(asp.load_models(cli_models), bad)
    assert str(e.value) == want
    broken = tmp_path / "m.json"
    broken.write_text("{")
    want = cli_error("extract", "--models", broken, task_recordings()[0])
    with pytest.raises(ValueError) as e:
        asp.load_models(broken)
    assert str(e.value) == want
    # A recording shorter than the models' minimum length: refused by Extractor::run.
    short = tmp_path / "short.csv"
    short.write_text("t,event,x,y,z\n0,0,1,1,1\n0.1,1,1,1,1\n0.2,0,1,1,1\n")
    want = cli_error("extract", "--models", cli_models, short, "--mode", "paper")
    with pytest.raises(ValueError) as e:
        asp.extract(asp.load_models(cli_models), short, "paper")
    assert str(e.value) == want
    with pytest.raises(OSError):
        asp.Recording.load(tmp_path / "missing.csv")


def test_arrays_and_parameters_are_checked_naming_the_field():
    t, ev, xyz = np.arange(4.0), np.zeros(4, bool), np.zeros((4, 3))
    with pytest.raises(ValueError, match=r"`xyz` has 3 samples, `t` has 4"):
        asp.Recording(t, ev, xyz[:3])
    with pytest.raises(ValueError, match=r"`xyz` must have 3 columns"):
        asp.Recording(t, ev, np.zeros((4, 2)))
    with pytest.raises(ValueError, match=r"`events` sample 1: expected 0 or 1, found 2"):
        asp.Recording(t, [0, 2, 0, 0], xyz)
    with pytest.raises(ValueError, match=r"`t` sample 2: time must be strictly increasing"):
        asp.Recording([0.0, 1.0, 1.0, 2.0], ev, xyz)
    bad = xyz.copy()
    bad[3, 1] = np.nan
    with pytest.raises(ValueError, match=r"`xyz` sample 3: not finite"):
        asp.Recording(t, ev, bad)
    with pytest.raises(ValueError, match=r"`labels` has 2 samples"):
        asp.Recording(t, ev, xyz, ["a", None])
    with pytest.raises(ValueError, match=r"`phmm_states` must be in 1..=1000, found 0"):
        asp.train(DATA, task=TASK, phmm_states=0)
    with pytest.raises(ValueError, match=r"`nms_iou` must be in \(0, 1\], found 1.5"):
        asp.train(DATA, task=TASK, nms_iou=1.5)
    r = asp.Recording(t, ev, xyz, ["a", "a", "", None])
    assert r.labels == ["a", "a", None, None] and len(r) == 4


def test_the_gil_is_released_during_compute(cli_models):
    """A Python thread keeps running while the engine computes (it could not if the GIL
    were held for the whole call)."""
    models = asp.load_models(cli_models)
    rec = asp.Recording.load(task_recordings()[-1])
    ticks = [0]
    done = threading.Event()

    def spin():
        while not done.is_set():
            ticks[0] += 1
            time.sleep(0.001)

    th = threading.Thread(target=spin)
    th.start()
    try:
        time.sleep(0.05)
        before = ticks[0]
        start = time.perf_counter()
        calls = 0
        # One call can take under 20 ms on a fast machine: repeat until the span is long
        # enough to tell a released GIL (about one tick per ms) from a held one.
        while calls == 0 or time.perf_counter() - start < 0.2:
            asp.extract(models, rec, "all")
            calls += 1
        elapsed = time.perf_counter() - start
        during = ticks[0] - before
    finally:
        done.set()
        th.join()
    # Held GIL: the spinner runs only between calls, about one tick per call; released, it
    # ticks through every call.
    assert during >= 5 * calls and during >= 20, f"{during} ticks in {calls} calls, {elapsed:.3f} s"


def test_extract_returns_what_the_cli_returns_by_default(open_world_models):
    """Accepted detections only, as `extract --json`; `candidates=True` adds the rejected best
    windows, as `--candidates`. Models of two tasks on a third task's recording reject some."""
    models = asp.load_models(open_world_models)
    rec_path = DATA / "bottle_opening" / "rec_003.csv"
    base = ["extract", "--models", open_world_models, rec_path, "--backend", "cpu",
            "--mode", "combined"]
    want = cli_json(*base)["actions"]
    want_all = cli_json(*base, "--candidates")["actions"]
    got = asp.extract(models, rec_path, "combined")
    got_all = asp.extract(models, rec_path, "combined", candidates=True)
    assert [d.as_dict() for d in got] == [{**ABSENT, **w} for w in want]
    assert [d.as_dict() for d in got_all] == [{**ABSENT, **w} for w in want_all]
    assert all(d.accepted for d in got)
    assert [d for d in got_all if d.accepted] == got
    assert any(not d.accepted for d in got_all), "no rejected window: the check would be empty"


def test_truth_equals_the_cli(cli_models):
    rec_path = task_recordings()[-1]
    want = cli_json("extract", "--models", cli_models, rec_path, "--backend", "cpu",
                    "--mode", "combined", "--truth")["truth"]
    got = asp.truth(asp.load_models(cli_models), rec_path, "combined")
    assert got == want and got["total"]["hits"] > 0


def test_keyword_defaults_are_the_clis():
    """Every keyword default comes from the library's one definition, so Python's equal the
    CLI's: the `[default: N]` of each flag in `--help`, the keyword's default in the
    signature."""
    import inspect
    import re

    flags = {
        "psm_states": ("train", "--states"),
        "epsilon": ("train", "--epsilon"),
        "phmm_states": ("train", "--phmm-states"),
        "pool_size": ("extract", "--pool-size"),
        "nms_iou": ("extract", "--nms-iou"),
        "pool_keep": ("extract", "--pool-keep"),
        "k": ("evaluate", "--top"),
        "seed": ("evaluate", "--seed"),
    }
    helps = {c: run_cli(c, "--help")[0] for c in {c for c, _ in flags.values()}}
    for key, (cmd, flag) in flags.items():
        text = helps[cmd]
        i = text.index(flag)
        m = re.search(r"\[default: ([0-9.]+)\]", text[i:])
        assert m, f"{cmd} {flag}: no default in --help"
        assert float(m.group(1)) == asp._D[key], (key, m.group(1), asp._D[key])
    params = {**inspect.signature(asp.train).parameters, **inspect.signature(asp.extract).parameters}
    for key in ["psm_states", "epsilon", "phmm_states", "pool_size", "nms_iou", "pool_keep", "k"]:
        assert params[key].default == asp._D[key], key
