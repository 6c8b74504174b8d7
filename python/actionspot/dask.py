"""Scale-out on Dask: extract from many recordings on a ``dask.distributed`` cluster.

The engine releases the GIL, so one worker process uses its threads; more workers (a
``LocalCluster`` here, a Slurm or Kubernetes cluster elsewhere) take more recordings at once.
The models travel once: they are serialised to their JSON text, scattered to every worker
(``broadcast=True``) and parsed there once per worker process, not once per task.

    from dask.distributed import Client
    from actionspot.dask import extract_many
    rows = extract_many(paths, "models", client=Client("tcp://scheduler:8786"), method="all")
"""

from __future__ import annotations

import os
from typing import Any, Dict, List, Optional, Sequence, Tuple, Union

import actionspot as _asp

#: One table row per detection: the recording's path, then every ``Detection`` field.
COLUMNS = ("recording",) + tuple(_asp.Detection.__dataclass_fields__)

# Per worker process: models parsed from the scattered JSON, keyed by the JSON's identity.
_CACHE: Dict[int, List[_asp.Model]] = {}


def _parsed(texts: Tuple[str, ...]) -> List[_asp.Model]:
    key = hash(texts)
    if key not in _CACHE:
        _CACHE.clear()
        _CACHE[key] = [_asp.Model.from_json(t) for t in texts]
    return _CACHE[key]


def _extract_one(path: str, texts: Tuple[str, ...], method: str, options: Dict[str, Any]):
    models = _parsed(texts)
    rows = []
    for d in _asp.extract(models, path, method, **options):
        row = {"recording": path}
        row.update(d.as_dict())
        rows.append(row)
    return rows


def extract_many(
    paths: Sequence[Union[str, "os.PathLike[str]"]],
    models: Union[str, "os.PathLike[str]", Sequence[_asp.Model]],
    client: Optional[Any] = None,
    method: str = "combined",
    **options: Any,
) -> List[Dict[str, Any]]:
    """Detections of ``method`` in every recording of ``paths`` (CSV files the workers can
    read), one Dask task per recording; ``options`` as for ``actionspot.extract``.

    Returns the table as a list of rows (dicts with ``COLUMNS``), in the order of ``paths``
    and, within a recording, in ``extract``'s order; ``pandas.DataFrame(rows)`` makes a frame.
    ``client`` is a ``dask.distributed.Client``; without one the current default client is
    used (``distributed.get_client()``). A failing recording raises its ``ValueError``, as
    ``extract`` would.
    """
    from distributed import get_client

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
    rows: List[Dict[str, Any]] = []
    for part in client.gather(futures):
        rows.extend(part)
    return rows
