"""Issue 20's Python rows, each guarded with the row that showed it: names that become paths
(14), the ranges the CLI refuses (15), exception types (16), keywords named in errors (11), and
a FIFO in a models directory (1)."""

import os
import subprocess
import sys

import numpy as np
import pytest

import actionspot as asp
from conftest import DATA, TASK, run_cli, task_recordings


def labelled_recordings():
    return [(p.stem, asp.Recording.load(p)) for p in task_recordings()[:3]]


def files_under(d):
    return sorted(str(p.relative_to(d)) for p in d.rglob("*"))


# 14. Path traversal: every name that becomes a path is refused where it enters.
@pytest.mark.parametrize("task", ["../../escaped", "a/b", "..", ".hidden", "C:x", ""])
def test_a_task_name_that_is_not_one_path_component_is_refused(tmp_path, task):
    before = files_under(tmp_path)
    with pytest.raises(ValueError, match=r"^`task` "):
        asp.train(recordings=labelled_recordings(), task=task, phmm_states=4)
    with pytest.raises(ValueError, match=r"^`task` "):
        asp.train(DATA, task=task, phmm_states=4)
    assert files_under(tmp_path) == before


def test_an_absolute_task_name_is_refused_before_anything_is_written(tmp_path):
    target = tmp_path / "anywhere"
    with pytest.raises(ValueError, match=r"^`task` name .* contains '/'"):
        asp.train(recordings=labelled_recordings(), task=str(target), phmm_states=4)
    assert not target.exists() and files_under(tmp_path) == []


def test_recording_names_are_checked_too():
    recs = labelled_recordings()
    recs[0] = ("../r", recs[0][1])
    with pytest.raises(ValueError, match=r"^`recordings` task \"peg_in_hole\": recording name"):
        asp.train(recordings=recs, task=TASK, phmm_states=4)


def test_the_cli_refuses_the_same_task_name_naming_its_flag(tmp_path):
    _, err, code = run_cli("train", DATA, "--out", tmp_path / "m", "--task", "../x", ok=False)
    assert code == 2 and "--task name \"../x\" contains '/'" in err
    assert not (tmp_path / "m").exists() and not (tmp_path / "x").exists()


def test_saved_models_stay_inside_out(cli_models, tmp_path):
    out = tmp_path / "out"
    paths = asp.save_models(asp.load_models(cli_models), out)
    assert paths and all(os.path.realpath(p).startswith(str(out) + os.sep) for p in paths)


# 15. The same ranges for the same parameters on both sides.
@pytest.mark.parametrize("k", [0, 100_001])
def test_k_outside_the_cli_range_is_refused(cli_models, k):
    rec = task_recordings()[0]
    _, err, code = run_cli("extract", "--models", cli_models, rec, "--mode", "paper",
                           "--top", k, ok=False)
    assert code == 2 and "1..=100000" in err
    models = asp.load_models(cli_models)
    with pytest.raises(ValueError, match=rf"^`k` must be in 1..=100000, found {k}$"):
        asp.extract(models, rec, method="paper", k=k)
    with pytest.raises(ValueError, match=rf"^`k` must be in 1..=100000, found {k}$"):
        asp.extract(models, rec, method="paper_mean", k=k)
    with pytest.raises(ValueError, match=rf"^`k` must be in 1..=100000, found {k}$"):
        asp.search(models[0], rec, k=k)
    with pytest.raises(ValueError, match=rf"^`k` must be in 1..=100000, found {k}$"):
        asp.evaluate(DATA, k=k, mode="paper")


def test_evaluate_k0_is_refused_before_any_training(tmp_path):
    # A dataset that would take minutes: the refusal must come first.
    import time

    t0 = time.perf_counter()
    with pytest.raises(ValueError, match=r"^`k` must be in"):
        asp.evaluate(DATA, k=0)
    assert time.perf_counter() - t0 < 20


@pytest.mark.parametrize("kw,flag", [("pool_size", "--pool-size"), ("pool_keep", "--pool-keep")])
@pytest.mark.parametrize("value", [0, 100_001])
def test_pool_ranges_match_the_cli(cli_models, kw, flag, value):
    rec = task_recordings()[0]
    _, err, code = run_cli("extract", "--models", cli_models, rec, flag, value, ok=False)
    assert code == 2 and "1..=100000" in err
    with pytest.raises(ValueError, match=rf"^`{kw}` must "):
        asp.extract(asp.load_models(cli_models), rec, **{kw: value})
    with pytest.raises(ValueError, match=rf"^`{kw}` must "):
        asp.train(DATA, task=TASK, **{kw: value})


# 11 (Python half). Errors name the keyword typed, not the library's field.
def test_errors_name_the_python_keyword():
    for kw in ("pool_size", "pool_keep"):
        with pytest.raises(ValueError) as e:
            asp.train(DATA, task=TASK, **{kw: 0})
        assert str(e.value) == f"`{kw}` must be at least 1, found 0"
        assert "psm_pool" not in str(e.value) and "keep_per_block" not in str(e.value)


# 16. TypeError for wrong types, OSError for I/O, ValueError for bad values; no conversion.
def test_missing_paths_raise_oserror(tmp_path):
    missing = tmp_path / "missing"
    for call in (
        lambda: asp.load_models(missing),
        lambda: asp.Recording.load(missing / "r.csv"),
        lambda: asp.train(missing, task=TASK),
        lambda: asp.evaluate(missing),
        lambda: asp.recordings_from_parquet(missing / "r.parquet"),
    ):
        with pytest.raises(FileNotFoundError) as e:
            call()
        assert isinstance(e.value, OSError) and str(missing) in str(e.value)


def test_wrong_types_raise_typeerror(cli_models):
    rec = asp.Recording.load(task_recordings()[0])
    models = asp.load_models(cli_models)
    with pytest.raises(TypeError, match=r"`recordings` item 0 \('a'\): expected a Recording, found int"):
        asp.train(recordings=[("a", 5)], task=TASK)
    with pytest.raises(TypeError, match=r"`recordings` item 0: expected a \(name, Recording\) pair"):
        asp.train(recordings=[rec], task=TASK)
    with pytest.raises(TypeError, match=r"`task` must be a str"):
        asp.train(DATA, task=5)
    with pytest.raises(TypeError, match=r"`k` must be an int, found str"):
        asp.extract(models, rec, "paper", k="3")
    with pytest.raises(TypeError, match=r"`k` must be an int, found float"):
        asp.extract(models, rec, "paper", k=3.0)
    with pytest.raises(TypeError, match=r"`k` must be an int, found bool"):
        asp.search(models[0], rec, k=True)
    with pytest.raises(TypeError, match=r"`epsilon` must be a real number, found complex"):
        asp.train(DATA, task=TASK, epsilon=0.01 + 0j)
    with pytest.raises(TypeError, match=r"`models` item 0: expected a Model, found str"):
        asp.extract(["m.json"], rec)
    with pytest.raises(TypeError, match=r"`model` must be a Model"):
        asp.search(str(cli_models), rec)
    with pytest.raises(TypeError, match=r"`recording` must be a path"):
        asp.extract(models, 5)
    with pytest.raises(TypeError, match=r"`path` must be a path"):
        asp.load_models(5)


def test_negative_counts_are_bad_values_not_overflow(cli_models):
    rec = task_recordings()[0]
    with pytest.raises(ValueError, match=r"`k` must not be negative, found -1"):
        asp.extract(asp.load_models(cli_models), rec, "paper", k=-1)
    with pytest.raises(ValueError, match=r"`seed` must not be negative"):
        asp.train(DATA, task=TASK, seed=-5)


def test_complex_and_non_numeric_arrays_are_refused_not_converted():
    n = 5
    t, ev, xyz = np.arange(n) * 0.1, np.zeros(n, bool), np.zeros((n, 3))
    with pytest.raises(TypeError, match=r"`t` is complex"):
        asp.Recording(t + 1j, ev, xyz)
    with pytest.raises(TypeError, match=r"`xyz` is complex"):
        asp.Recording(t, ev, xyz.astype(complex))
    with pytest.raises(TypeError, match=r"`t` must hold real numbers, found dtype <U"):
        asp.Recording([str(v) for v in t], ev, xyz)
    with pytest.raises(TypeError, match=r"`t` must hold real numbers, found dtype bool"):
        asp.Recording(np.ones(n, bool), ev, xyz)
    with pytest.raises(TypeError, match=r"`events` must hold 0/1 or booleans"):
        asp.Recording(t, ev.astype(complex), xyz)
    with pytest.raises(TypeError, match=r"`labels` sample 1: expected str or None, found int"):
        asp.Recording(t, ev, xyz, ["a", 5, None, None, None])
    with pytest.raises(TypeError, match=r"`labels` must be a sequence"):
        asp.Recording(t, ev, xyz, "aaaaa")
    # A real array still works, and integers are exact.
    r = asp.Recording(np.arange(n), ev, xyz.astype(int))
    assert r.t.dtype == np.float64 and list(r.t) == list(range(n))


# 1 (Python half). A FIFO named x.json in a models directory must not block load_models.
@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="no FIFOs on this platform")
def test_load_models_skips_a_fifo(cli_models, tmp_path):
    import shutil

    d = tmp_path / "models"
    shutil.copytree(cli_models, d)
    task_dir = next(p for p in d.iterdir() if p.is_dir())
    os.mkfifo(task_dir / "x.json")
    code = (
        "import sys, actionspot as asp; "
        "print(len(asp.load_models(sys.argv[1])))"
    )
    # In a child process with a timeout: a blocking open would hang this test, not fail it.
    p = subprocess.run([sys.executable, "-c", code, str(d)], capture_output=True, text=True,
                       timeout=60)
    assert p.returncode == 0, p.stderr
    assert int(p.stdout) == len(asp.load_models(cli_models))
