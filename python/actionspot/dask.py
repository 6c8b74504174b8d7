"""Scale-out on Dask: extract from many recordings on a ``dask.distributed`` cluster.

The engine releases the GIL, so one worker process uses its threads; more workers (a
``LocalCluster`` here, a Slurm or Kubernetes cluster elsewhere) take more recordings at once.
The models travel once: they are serialised to their JSON text, scattered to every worker
(``broadcast=True``) and parsed there once per worker process, not once per task.

    from dask.distributed import Client
    from actionspot.dask import extract_many
    batch = extract_many(paths, "models", client=Client("tcp://scheduler:8786"), method="all")
    batch.rows, batch.failures, batch.to_pandas()

As the CLI's batch, a recording that fails does not lose the others: its error comes back in
``failures`` beside the rows of the rest.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from typing import Any, Dict, List, Optional, Sequence, Tuple, Union

import actionspot as _asp

#: One table row per detection: the recording's path, then every ``Detection`` field.
COLUMNS = ("recording",) + tuple(_asp.Detection.__dataclass_fields__)


@dataclass
class Batch:
    """What ``extract_many`` returns: the detections of every recording that succeeded, as
    rows (dicts with ``COLUMNS``, in the order of the paths), and one entry per recording that
    failed: ``{"recording": path, "error": message, "type": exception class name}``, as the
    CLI's batch writes ``{"recording": PATH, "error": MESSAGE}``."""

    rows: List[Dict[str, Any]] = field(default_factory=list)
    failures: List[Dict[str, str]] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        """Whether every recording succeeded (the CLI's exit code 0)."""
        return not self.failures

    def to_pandas(self) -> Any:
        """The rows as a ``pandas.DataFrame`` with ``COLUMNS`` (kept when there are no rows)."""
        return _asp._pandas().DataFrame(self.rows, columns=list(COLUMNS))

# Per worker process: models parsed from the scattered JSON, keyed by the JSON's identity.
_CACHE: Dict[int, List[_asp.Model]] = {}


def _parsed(texts: Tuple[str, ...]) -> List[_asp.Model]:
    key = hash(texts)
    if key not in _CACHE:
        _CACHE.clear()
        _CACHE[key] = [_asp.Model.from_json(t) for t in texts]
    return _CACHE[key]


def _extract_one(path: str, texts: Tuple[str, ...], method: str, options: Dict[str, Any]):
    """(rows, None) or (None, failure): a bad recording is data for the caller, not an
    exception that would cancel the gather."""
    models = _parsed(texts)
    try:
        dets = _asp.extract(models, path, method, **options)
    except (ValueError, OSError) as e:
        return None, {"recording": path, "error": str(e), "type": type(e).__name__}
    rows = []
    for d in dets:
        row = {"recording": path}
        row.update(d.as_dict())
        rows.append(row)
    return rows, None


def extract_many(
    paths: Sequence[Union[str, "os.PathLike[str]"]],
    models: Union[str, "os.PathLike[str]", Sequence[_asp.Model]],
    client: Optional[Any] = None,
    method: str = "combined",
    **options: Any,
) -> Batch:
    """Detections of ``method`` in every recording of ``paths`` (CSV or Parquet files the
    workers can read), one Dask task per recording; ``options`` as for ``actionspot.extract``.

    Returns a ``Batch``: ``rows`` (dicts with ``COLUMNS``) in the order of ``paths`` and,
    within a recording, in ``extract``'s order; ``failures`` for the recordings that raised
    (``ValueError``/``OSError``: unreadable or invalid files), the others carrying on as the
    CLI's batch does. ``client`` is a ``dask.distributed.Client``; without one the current
    default client is used (``distributed.get_client()``). Errors before any recording runs
    (no models, a bad option) raise.
    """
    from distributed import get_client

    if "as_frame" in options:
        raise TypeError("extract_many returns a Batch: use Batch.to_pandas() for a frame")
    # A bad option is refused once, here, not once per recording.
    _asp._check_extract_options(method, **options)
    if client is None:
        client = get_client()
    if isinstance(models, (str, os.PathLike)):
        models = _asp.load_models(os.fspath(models))
    texts = tuple(m.to_json() for m in models)
    if not texts:
        raise ValueError("no models to extract with")
    # A list is scattered element by element: wrap the tuple so it travels as one object. A
    # fresh key per call (hash=False): with content-hashed keys, the release of a previous
    # call's future can drop the data this call just scattered under the same key.
    [shared] = client.scatter([texts], broadcast=True, hash=False)
    futures = client.map(
        _extract_one,
        [os.fspath(p) for p in paths],
        texts=shared,
        method=method,
        options=options,
        pure=False,
    )
    batch = Batch()
    for rows, failure in client.gather(futures):
        if failure is not None:
            batch.failures.append(failure)
        else:
            batch.rows.extend(rows)
    return batch
