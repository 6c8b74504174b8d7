"""actionspot.dask.extract_many on a LocalCluster of 2 worker processes equals extracting each
recording in this process."""

import pytest

import actionspot as asp
from conftest import DATA, run_cli

distributed = pytest.importorskip("distributed")
from actionspot.dask import COLUMNS, extract_many  # noqa: E402


@pytest.fixture(scope="module")
def client():
    from distributed import Client, LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                      dashboard_address=None) as cluster, Client(cluster) as c:
        yield c


@pytest.mark.parametrize("method", ["combined", "all"])
def test_extract_many_equals_serial(cli_models, client, method):
    paths = sorted(DATA.glob("peg_in_hole/*.csv"))[-4:] + sorted(DATA.glob("box_opening/*.csv"))[:2]
    batch = extract_many(paths, cli_models, client=client, method=method)
    assert batch.ok and batch.failures == []
    rows = batch.rows
    models = asp.load_models(cli_models)
    want = []
    for p in paths:
        for d in asp.extract(models, p, method):
            want.append({"recording": str(p), **d.as_dict()})
    assert rows and rows == want
    assert all(tuple(r) == COLUMNS for r in rows)
    assert len(client.scheduler_info()["workers"]) == 2
    # The models were parsed at most once per worker process, however many tasks it ran.
    cached = client.run(lambda: len(__import__("actionspot.dask").dask._CACHE))
    assert all(n <= 1 for n in cached.values()) and sum(cached.values()) >= 1


def test_a_bad_recording_does_not_lose_the_others(cli_models, client, tmp_path):
    """As the CLI's batch: the broken file comes back as a failure beside every other
    recording's rows."""
    bad = tmp_path / "bad.csv"
    bad.write_text("t,event,x,y,z\n0,0,1,1,1\n0,0,1,1,1\n")
    missing = tmp_path / "missing.csv"
    good = sorted(DATA.glob("peg_in_hole/*.csv"))[:2]
    paths = [good[0], bad, missing, good[1]]
    batch = extract_many(paths, cli_models, client=client)
    assert not batch.ok
    assert [f["recording"] for f in batch.failures] == [str(bad), str(missing)]
    assert "strictly increasing" in batch.failures[0]["error"]
    assert batch.failures[0]["type"] == "ValueError"
    assert batch.failures[1]["type"] == "FileNotFoundError"
    want = extract_many(good, cli_models, client=client).rows
    assert want and batch.rows == want
    # The CLI's batch carries on the same way, naming the failure on its line.
    _, _, code = run_cli("extract", "--models", cli_models, *paths, "--mode", "combined",
                         ok=False)
    assert code == 1


def test_a_bad_option_raises_once_before_any_recording_runs(cli_models, client):
    paths = sorted(DATA.glob("peg_in_hole/*.csv"))[:2]
    with pytest.raises(ValueError, match=r"^`pool_size` must be at least 1"):
        extract_many(paths, cli_models, client=client, pool_size=0)
    with pytest.raises(ValueError, match=r"^`k` must be in 1..=100000"):
        extract_many(paths, cli_models, client=client, method="paper", k=0)
    with pytest.raises(TypeError, match=r"^`k` must be an int"):
        extract_many(paths, cli_models, client=client, method="paper", k="3")


def test_the_batch_as_a_frame(cli_models, client):
    pd = pytest.importorskip("pandas", reason="pandas is not installed")
    paths = sorted(DATA.glob("peg_in_hole/*.csv"))[:2]
    batch = extract_many(paths, cli_models, client=client)
    df = batch.to_pandas()
    assert list(df.columns) == list(COLUMNS) and df.to_dict("records") == batch.rows


def test_repeated_calls_with_the_same_models(cli_models, client):
    """Back-to-back calls scatter the same models again; none loses its data (with
    content-hashed scatter keys the first call's release dropped the second call's models)."""
    paths = sorted(DATA.glob("peg_in_hole/*.csv"))[:3]
    first = extract_many(paths, cli_models, client=client).rows
    assert first
    for _ in range(3):
        assert extract_many(paths, cli_models, client=client).rows == first
