"""actionspot.dask.extract_many on a LocalCluster of 2 worker processes equals extracting each
recording in this process."""

import pytest

import actionspot as asp
from conftest import DATA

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
    rows = extract_many(paths, cli_models, client=client, method=method)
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


def test_a_bad_recording_raises_its_error(cli_models, client, tmp_path):
    bad = tmp_path / "bad.csv"
    bad.write_text("t,event,x,y,z\n0,0,1,1,1\n0,0,1,1,1\n")
    with pytest.raises(ValueError, match="strictly increasing"):
        extract_many([bad], cli_models, client=client)


def test_repeated_calls_with_the_same_models(cli_models, client):
    """Back-to-back calls scatter the same models again; none loses its data (with
    content-hashed scatter keys the first call's release dropped the second call's models)."""
    paths = sorted(DATA.glob("peg_in_hole/*.csv"))[:3]
    first = extract_many(paths, cli_models, client=client)
    for _ in range(3):
        assert extract_many(paths, cli_models, client=client) == first
