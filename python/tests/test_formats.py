"""pandas both ways and Parquet (docs/data-format.md): a frame or a Parquet file with the CSV's
column names is the same recording as the CSV; detections come back as a frame; defects name
the column and the row. Skipped, saying so, where pandas or pyarrow is not installed
(scripts/ci-python.sh installs both, so CI runs these)."""

import importlib.util

import numpy as np
import pytest

import actionspot as asp
from conftest import DATA, cli_json, task_recordings

pd = pytest.importorskip("pandas", reason="pandas is not installed: pip install 'actionspot[pandas]'")


# The same floats the Rust parser reads: pandas before 3 parses 1 ulp off unless asked.
EXACT = {} if int(pd.__version__.split(".")[0]) >= 3 else {"float_precision": "round_trip"}


def csv_frame(path):
    return pd.read_csv(path, keep_default_na=False, **EXACT)


def test_a_frame_with_the_csv_columns_is_the_csv_recording():
    for path in (task_recordings()[0], sorted((DATA / "milk_pouring").glob("*.csv"))[0]):
        want = asp.Recording.load(path)
        got = asp.Recording.from_dataframe(csv_frame(path))
        assert got.to_csv() == want.to_csv()
        # And back: to_dataframe gives the same frame's recording again.
        assert asp.Recording.from_dataframe(want.to_dataframe()).to_csv() == want.to_csv()


def test_event_channels_nan_labels_and_other_columns():
    df = pd.DataFrame({
        "t": [0.0, 0.1, 0.2], "event": [0, 1, 0], "event:cup": [False, True, False],
        "x": [1.0, 2.0, 3.0], "y": [0.0] * 3, "z": [0.0] * 3,
        "label": ["grasp", np.nan, None], "note": ["ignored"] * 3,
    })
    r = asp.Recording.from_dataframe(df)
    assert r.labels == ["grasp", None, None]
    assert list(r.channels) == ["cup"] and r.channels["cup"].tolist() == [False, True, False]
    assert r.to_csv().splitlines()[0] == "t,event,event:cup,x,y,z,label"
    assert list(r.to_dataframe().columns) == ["t", "event", "event:cup", "x", "y", "z", "label"]


def test_frame_defects_name_the_column_and_the_row():
    ok = {"t": [0.0, 0.1, 0.2], "event": [0, 0, 1], "x": [0.0] * 3, "y": [0.0] * 3, "z": [0.0] * 3}
    with pytest.raises(ValueError, match=r"column `z` is missing"):
        asp.Recording.from_dataframe(pd.DataFrame({k: v for k, v in ok.items() if k != "z"}))
    with pytest.raises(ValueError, match=r"column `x` row 1: missing value"):
        asp.Recording.from_dataframe(pd.DataFrame({**ok, "x": [0.0, np.nan, 0.0]}))
    with pytest.raises(ValueError, match=r"`event` sample 2: expected 0 or 1, found 2"):
        asp.Recording.from_dataframe(pd.DataFrame({**ok, "event": [0, 0, 2]}))
    with pytest.raises(TypeError, match=r"`y` must hold real numbers"):
        asp.Recording.from_dataframe(pd.DataFrame({**ok, "y": ["a", "b", "c"]}))
    with pytest.raises(TypeError, match=r"`t` is complex"):
        asp.Recording.from_dataframe(pd.DataFrame({**ok, "t": [0j, 1j, 2j]}))
    with pytest.raises(ValueError, match=r"holds 2 recordings"):
        asp.Recording.from_dataframe(pd.DataFrame({**ok, "recording": ["a", "b", "a"]}))
    with pytest.raises(TypeError, match=r"expected a pandas.DataFrame"):
        asp.Recording.from_dataframe({"t": [0.0]})


def test_a_long_frame_splits_by_recording_and_trains_as_the_files():
    paths = task_recordings()[:3]
    parts = [csv_frame(p).assign(recording=p.stem) for p in paths]
    long = pd.concat(parts, ignore_index=True)
    got = asp.recordings_from_dataframe(long)
    assert [n for n, _ in got] == [p.stem for p in paths]
    for (_, r), p in zip(got, paths):
        assert r.to_csv() == asp.Recording.load(p).to_csv()


def test_detections_as_a_frame(cli_models):
    models = asp.load_models(cli_models)
    rec = task_recordings()[-1]
    dets = asp.extract(models, rec, "all")
    df = asp.extract(models, rec, "all", as_frame=True)
    assert list(df.columns) == list(asp.Detection.__dataclass_fields__)
    assert len(df) == len(dets) > 0
    assert df.to_dict("records") == [d.as_dict() for d in dets]
    empty = asp.detections_frame([])
    assert len(empty) == 0 and list(empty.columns) == list(df.columns)


# Parquet: written by pyarrow (what pandas users have), read by the Rust library.
needs_pyarrow = pytest.mark.skipif(
    importlib.util.find_spec("pyarrow") is None,
    reason="pyarrow is not installed (these tests write Parquet files with it)",
)


@needs_pyarrow
@pytest.mark.parametrize("compression", ["snappy", "zstd", "gzip", "lz4", None])
def test_a_parquet_file_is_the_csv_recording(tmp_path, compression):
    path = task_recordings()[0]
    pq = tmp_path / f"{path.stem}.parquet"
    csv_frame(path).to_parquet(pq, compression=compression)
    want = asp.Recording.load(path).to_csv()
    assert asp.Recording.from_parquet(pq).to_csv() == want
    assert asp.Recording.load(pq).to_csv() == want
    [(name, r)] = asp.recordings_from_parquet(pq)
    assert name == path.stem and r.to_csv() == want


@needs_pyarrow
def test_a_long_parquet_table_and_the_cli_reading_parquet(cli_models, tmp_path):
    paths = task_recordings()[:3]
    long = pd.concat([csv_frame(p).assign(recording=p.stem) for p in paths], ignore_index=True)
    # Flags as booleans: a documented type (integers 0/1 are the other).
    long["event"] = long["event"].astype(bool)
    table = tmp_path / "all.parquet"
    long.to_parquet(table)
    got = asp.recordings_from_parquet(table)
    assert [n for n, _ in got] == [p.stem for p in paths]
    assert [r.to_csv() for _, r in got] == [asp.Recording.load(p).to_csv() for p in paths]
    with pytest.raises(ValueError, match=r"field `recording`: holds 3 recordings"):
        asp.Recording.from_parquet(table)
    # The CLI extracts from a .parquet recording as from its CSV.
    one = tmp_path / "one.parquet"
    csv_frame(paths[0]).to_parquet(one)
    a = cli_json("extract", "--models", cli_models, paths[0], "--mode", "combined")
    b = cli_json("extract", "--models", cli_models, one, "--mode", "combined")
    assert a["actions"] and a == b


@needs_pyarrow
def test_parquet_defects_name_the_file_the_column_and_the_row(tmp_path):
    ok = {"t": [0.0, 0.1, 0.2], "event": [0, 0, 1], "x": [0.0] * 3, "y": [0.0] * 3, "z": [0.0] * 3}
    cases = [
        ({**ok, "t": [0.0, 0.2, 0.1]}, r"field `t`: row 3: time must be strictly increasing"),
        ({**ok, "event": [0, 3, 1]}, r"field `event`: row 2: expected 0 or 1, found \"3\""),
        ({**ok, "x": [0.0, None, 0.0]}, r"field `x`: row 2: expected a number, found null"),
        ({**ok, "y": ["a", "b", "c"]}, r"field `y`: row 1: expected a number, found the string \"a\""),
        ({k: v for k, v in ok.items() if k != "z"}, r"field `z`: required column missing"),
        ({**ok, "label": ["a", "../x", None]}, r"field `label`: row 2: name \"../x\" contains '/'"),
    ]
    for k, (cols, msg) in enumerate(cases):
        p = tmp_path / f"bad{k}.parquet"
        pd.DataFrame(cols).to_parquet(p)
        with pytest.raises(ValueError, match=msg) as e:
            asp.Recording.from_parquet(p)
        assert str(e.value).startswith(str(p)), e.value
    garbage = tmp_path / "garbage.parquet"
    garbage.write_bytes(b"PAR1" + b"\x00" * 64 + b"PAR1")
    with pytest.raises(ValueError, match=r"not a readable Parquet file"):
        asp.Recording.from_parquet(garbage)
