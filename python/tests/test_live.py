"""asp.Stream (live extraction) against itself chunked at random, and against the CLI's
`watch` and `extract --psm-per-block 8 --period S` of the same observation."""

import json

import numpy as np
import pytest

import actionspot as asp
from conftest import DATA, run_cli

PERIOD = 1.0 / 30.0
# The flag of `watch` (and `extract`) per Stream method.
WATCH_FLAG = {"all": ["--all"], "open": ["--open"], "joint": ["--decode"],
              "decode": ["--task", "peg_in_hole"]}


@pytest.fixture(scope="module")
def stream_file(tmp_path_factory):
    """Shipped recordings the open-world models never saw, end to end (times shifted so they
    increase): a stream of about 5,000 samples, several blocks of 1,024 starts."""
    parts = [DATA / "peg_in_hole" / f"rec_{i:03}.csv" for i in (8, 9, 10)]
    parts += [DATA / "box_opening" / f"rec_{i:03}.csv" for i in (10, 11, 12)]
    ts, evs, xyzs = [], [], []
    offset = 0.0
    for p in parts:
        r = asp.Recording.load(p)
        t = r.t - r.t[0] + offset
        ts.append(t)
        evs.append(r.events)
        xyzs.append(r.xyz)
        offset = t[-1] + PERIOD
    t, ev, xyz = np.concatenate(ts), np.concatenate(evs), np.concatenate(xyzs)
    path = tmp_path_factory.mktemp("stream") / "stream.csv"
    rec = asp.Recording(t, ev, xyz)
    path.write_text(rec.to_csv())
    return path, asp.Recording.load(path)


def one_shot(models, rec, method):
    task = "peg_in_hole" if method == "decode" else None
    s = asp.Stream(models, method, task=task)
    got = s.push(rec.t, rec.events, rec.xyz)
    return got + s.finish()


def chunked(models, rec, method, sizes):
    task = "peg_in_hole" if method == "decode" else None
    s = asp.Stream(models, method, task=task)
    t, ev, xyz = rec.t, rec.events, rec.xyz
    out, a, k = [], 0, 0
    while a < len(t):
        b = min(a + sizes[k % len(sizes)], len(t))
        # Lists as well as arrays.
        if k % 3 == 0:
            out += s.push(t[a:b].tolist(), ev[a:b].astype(int).tolist(), xyz[a:b].tolist())
        else:
            out += s.push(t[a:b], ev[a:b], xyz[a:b])
        a, k = b, k + 1
    assert len(s) == len(t)
    return out + s.finish()


def without_decision(d):
    x = d.as_dict() if isinstance(d, asp.Detection) else dict(d)
    for k in ("decided", "decided_s", "wall_s"):
        x.pop(k, None)
    return x


def by_window(ds):
    return sorted(ds, key=lambda x: (x["model"], x["start"], x["end"]))


@pytest.mark.parametrize("method", ["joint", "all", "open", "decode"])
def test_stream_equals_chunked_watch_and_extract(open_world_models, stream_file, method):
    path, rec = stream_file
    models = asp.load_models(open_world_models)
    want = one_shot(models, rec, method)
    assert want, "nothing found: the comparison would be empty"
    assert all(isinstance(d, asp.Detection) for d in want)
    assert all(d.decided is not None and d.decided >= d.end for d in want)
    assert all(d.decided_s == rec.t[d.decided] for d in want)
    rng = np.random.default_rng(23)
    for sizes in ([1], list(rng.integers(1, 10_000, 20)), list(rng.integers(1, 700, 40))):
        got = chunked(models, rec, method, [int(x) for x in sizes])
        # The same detections, decided at the same samples, in the same order.
        assert got == want, f"chunks {sizes[:5]}..."
    # Something is final before the end when the stream is longer than a few blocks, except
    # where the method's rule keeps it open (docs/live.md).
    if method == "all":
        assert any(d.decided < len(rec) - 1 for d in want)

    # The CLI's `watch` of the file: the same lines, in the same order.
    out, _, _ = run_cli("watch", "--models", open_world_models, path, "--backend", "cpu",
                        *WATCH_FLAG[method])
    lines = [json.loads(l) for l in out.splitlines() if l.strip()]
    assert [{**{k: None for k in ("channel_score", "confidence")}, **{
        k: v for k, v in l.items() if k != "wall_s"}} for l in lines] == [d.as_dict() for d in want]

    # `extract` of the whole file with the stream's two settings: the same detections.
    flags = ["--psm-per-block", "8", "--period", repr(PERIOD), "--backend", "cpu", "--json"]
    if method == "open":
        flags.append("--candidates")
    ex = json.loads(run_cli("extract", "--models", open_world_models, path,
                            *WATCH_FLAG[method], *flags)[0])["actions"]
    absent = {"channel_score": None, "confidence": None}
    assert by_window([{**absent, **d} for d in ex]) == by_window(
        [without_decision(d) for d in want])


def test_push_after_finish_and_bad_chunks(open_world_models, stream_file):
    _, rec = stream_file
    models = asp.load_models(open_world_models)
    s = asp.Stream(models, "all")
    t, ev, xyz = rec.t[:100], rec.events[:100], rec.xyz[:100]
    with pytest.raises(ValueError, match=r"`xyz` must be n x 3"):
        s.push(t, ev, xyz[:, :2])
    with pytest.raises(ValueError, match=r"`xyz` must be n x 3"):
        s.push(t, ev, xyz.ravel())
    with pytest.raises(ValueError, match=r"`events` has 99 samples, `t` has 100"):
        s.push(t, ev[:99], xyz)
    with pytest.raises(ValueError, match=r"`t` must be 1-dimensional"):
        s.push(t.reshape(10, 10), ev, xyz)
    with pytest.raises(ValueError, match=r"`events` sample 3: expected 0 or 1"):
        s.push(t, np.where(np.arange(100) == 3, 2, 0), xyz)
    with pytest.raises(TypeError, match=r"`t` must hold real numbers"):
        s.push(["a"] * 100, ev, xyz)
    bad = xyz.copy()
    bad[7, 1] = np.nan
    with pytest.raises(ValueError, match=r"xyz.*sample 7"):
        s.push(t, ev, bad)
    # A refused chunk leaves the stream as it was.
    assert len(s) == 0
    assert s.push(t, ev, xyz) == [] and len(s) == 100
    # Time must go on increasing after the last sample pushed.
    with pytest.raises(ValueError, match=r"sample 100: time must be strictly increasing"):
        s.push(t[:1], ev[:1], xyz[:1])
    assert s.push([], [], []) == []
    s.push(rec.t[100:], rec.events[100:], rec.xyz[100:])
    s.finish()
    with pytest.raises(ValueError, match=r"the stream has finished"):
        s.push(rec.t[-1:] + 1.0, rec.events[-1:], rec.xyz[-1:])
    assert s.finish() == []


def test_methods_a_stream_cannot_run_are_refused(open_world_models):
    models = asp.load_models(open_world_models)
    with pytest.raises(ValueError, match=r"cannot extract from a stream"):
        asp.Stream(models, "combined")
    with pytest.raises(ValueError, match=r"period"):
        asp.Stream(models, "joint", period=0.0)
    with pytest.raises(TypeError, match=r"`method` must be a str"):
        asp.Stream(models, 3)


def test_extract_joint_carries_confidence(open_world_models, stream_file):
    """Joint decoding's detections have a calibrated confidence, which the dataclass holds."""
    path, _ = stream_file
    models = asp.load_models(open_world_models)
    want = json.loads(run_cli("extract", "--models", open_world_models, path, "--decode",
                              "--backend", "cpu", "--json")[0])["actions"]
    got = asp.extract(models, path, "joint")
    assert want and all(d.confidence is not None for d in got)
    assert [d.as_dict() for d in got] == [
        {"channel_score": None, "decided": None, "decided_s": None, **w} for w in want]
