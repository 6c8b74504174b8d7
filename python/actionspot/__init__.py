"""actionspot: find known manipulation actions in long observations (PSM + PHMM), from Python.

The engine is the Rust library the ``actionspot`` CLI is built on; every function here calls
the same code the CLI does and returns what the CLI's ``--json`` prints, as plain Python
objects. Bad input raises ``ValueError`` with the message the CLI prints (``OSError`` for a
missing or unreadable file). The GIL is released while the engine computes, so threads and
Dask workers run in parallel.

    import numpy as np, actionspot as asp
    rec = asp.Recording(t, events, xyz)            # numpy arrays, validated
    models = asp.load_models("models")             # or asp.train(dataset="data")
    for d in asp.extract(models, rec, method="all"):
        print(d.task, d.action, d.start_s, d.end_s, d.score)
"""

from __future__ import annotations

import json
import os
import warnings as _warnings
from dataclasses import dataclass, asdict
from typing import Any, Dict, Iterable, List, Optional, Sequence, Tuple, Union

import numpy as np

from . import _native
from ._native import Model, load_models

__all__ = [
    "Recording",
    "Model",
    "Detection",
    "Candidate",
    "load_models",
    "save_models",
    "train",
    "extract",
    "search",
    "score",
    "evaluate",
]

PathLike = Union[str, "os.PathLike[str]"]


def _events(events: Any) -> np.ndarray:
    ev = np.asarray(events)
    if ev.ndim != 1:
        raise ValueError(f"`events` must be 1-dimensional, found shape {ev.shape}")
    if ev.dtype == np.bool_:
        return np.ascontiguousarray(ev)
    bad = np.flatnonzero((ev != 0) & (ev != 1))
    if bad.size:
        k = int(bad[0])
        raise ValueError(f"`events` sample {k}: expected 0 or 1, found {ev[k].item()!r}")
    return np.ascontiguousarray(ev.astype(np.bool_))


class Recording:
    """One observation: ``t`` (s, strictly increasing), ``events`` (0/1), ``xyz`` (n x 3) and
    optional per-sample ``labels`` (str or None). Validated like a recording CSV."""

    __slots__ = ("_native",)

    def __init__(
        self,
        t: Any,
        events: Any,
        xyz: Any,
        labels: Optional[Sequence[Optional[str]]] = None,
    ) -> None:
        t = np.ascontiguousarray(np.asarray(t, dtype=np.float64))
        if t.ndim != 1:
            raise ValueError(f"`t` must be 1-dimensional, found shape {t.shape}")
        xyz = np.ascontiguousarray(np.asarray(xyz, dtype=np.float64))
        if xyz.ndim != 2:
            raise ValueError(f"`xyz` must be n x 3, found shape {xyz.shape}")
        if labels is not None:
            labels = [None if (l is None or l == "") else str(l) for l in labels]
        self._native = _native.Recording(t, _events(events), xyz, labels)

    @classmethod
    def _wrap(cls, native: "_native.Recording") -> "Recording":
        r = cls.__new__(cls)
        r._native = native
        return r

    @classmethod
    def load(cls, path: PathLike) -> "Recording":
        """Load a recording CSV (columns ``t,event,x,y,z[,label]``)."""
        return cls._wrap(_native.Recording.load(os.fspath(path)))

    @classmethod
    def from_csv(cls, text: str, name: str = "<string>") -> "Recording":
        return cls._wrap(_native.Recording.from_csv(text, name))

    def to_csv(self) -> str:
        return self._native.to_csv()

    def __len__(self) -> int:
        return len(self._native)

    @property
    def t(self) -> np.ndarray:
        return self._native.t

    @property
    def events(self) -> np.ndarray:
        return self._native.events

    @property
    def xyz(self) -> np.ndarray:
        return self._native.xyz

    @property
    def labels(self) -> List[Optional[str]]:
        return self._native.labels

    def __repr__(self) -> str:
        return repr(self._native)


@dataclass(frozen=True)
class Detection:
    """One found occurrence (the CLI's ``extract --json`` ``actions`` entries)."""

    task: str
    action: str
    model: int
    start: int
    end: int
    start_s: float
    end_s: float
    psm_score: float
    phmm_score: float
    phmm_mean: float
    score: Optional[float]
    margin: Optional[float]
    accepted: bool
    #: Channel score, for models trained on data with event channels (``event:<name>``).
    channel_score: Optional[float] = None

    def as_dict(self) -> Dict[str, Any]:
        return asdict(self)


@dataclass(frozen=True)
class Candidate:
    """One PSM window of ``search`` (the CLI's ``search --json`` ``candidates``)."""

    start: int
    end: int
    score: float


def _warn(messages: Iterable[str]) -> None:
    for m in messages:
        _warnings.warn(m, stacklevel=3)


def save_models(models: Sequence[Model], out: PathLike) -> List[str]:
    """Write models as the CLI's ``train --out`` does (``<out>/<task>/<action>.json``)."""
    paths = []
    for m in models:
        p = os.path.join(os.fspath(out), m.rel_path())
        os.makedirs(os.path.dirname(p), exist_ok=True)
        tmp = p + ".tmp"
        with open(tmp, "w", encoding="utf-8") as f:
            f.write(m.to_json())
        os.replace(tmp, p)
        paths.append(p)
    return paths


def train(
    dataset: Optional[PathLike] = None,
    *,
    recordings: Optional[Sequence[Tuple[str, Recording]]] = None,
    task: Optional[str] = None,
    psm_states: int = 10,
    epsilon: float = 0.01,
    phmm_states: int = 50,
    pool_size: int = 200,
    nms_iou: float = 0.5,
    pool_keep: int = 64,
    seed: int = 2014,
    backend: str = "cpu",
) -> List[Model]:
    """Train calibrated models, as ``actionspot train``: from a dataset directory
    (``<root>/<task>/<recording>.csv``; all tasks or ``task``), or from in-memory
    ``recordings`` (``[(name, Recording), ...]``, labelled) of one ``task``."""
    native_recs = None
    if recordings is not None:
        native_recs = [(str(n), r._native) for n, r in recordings]
    models, warns = _native.train(
        None if dataset is None else os.fspath(dataset),
        native_recs,
        task,
        psm_states,
        epsilon,
        phmm_states,
        pool_size,
        nms_iou,
        pool_keep,
        seed,
        backend,
    )
    _warn(warns)
    return models


def _models(models: Union[Model, Sequence[Model], PathLike]) -> List[Model]:
    if isinstance(models, Model):
        return [models]
    if isinstance(models, (str, os.PathLike)):
        return load_models(os.fspath(models))
    return list(models)


def _recording(recording: Union[Recording, PathLike]) -> "_native.Recording":
    if isinstance(recording, Recording):
        return recording._native
    return _native.Recording.load(os.fspath(recording))


def extract(
    models: Union[Model, Sequence[Model], PathLike],
    recording: Union[Recording, PathLike],
    method: str = "combined",
    *,
    k: int = 30,
    task: Optional[str] = None,
    min_len: Optional[int] = None,
    max_len: Optional[int] = None,
    pool_size: int = 200,
    nms_iou: float = 0.5,
    pool_keep: int = 64,
    backend: str = "cpu",
) -> List[Detection]:
    """Detections of ``method`` (``paper``, ``paper_mean``, ``psm_only``, ``diverse``,
    ``combined``, ``all``, ``decode`` with ``task``), as ``actionspot extract --json``."""
    text = _native.extract_json(
        _models(models),
        _recording(recording),
        method,
        k,
        task,
        min_len,
        max_len,
        pool_size,
        nms_iou,
        pool_keep,
        backend,
    )
    return [Detection(**d) for d in json.loads(text)]


def search(
    model: Model,
    recording: Union[Recording, PathLike],
    *,
    k: int = 30,
    min_len: Optional[int] = None,
    max_len: Optional[int] = None,
    backend: str = "cpu",
) -> List[Candidate]:
    """The K best PSM windows (the paper's first stage), as ``actionspot search --json``."""
    text = _native.search_json(model, _recording(recording), k, min_len, max_len, backend)
    return [Candidate(**c) for c in json.loads(text)]


def score(
    model: Model,
    recording: Union[Recording, PathLike],
    start: Optional[int] = None,
    end: Optional[int] = None,
) -> Dict[str, Any]:
    """PSM and PHMM log-likelihoods of samples ``start..=end``, as ``actionspot score --json``."""
    return json.loads(_native.score_json(model, _recording(recording), start, end))


def evaluate(
    dataset: PathLike,
    *,
    seed: int = 2014,
    k: int = 30,
    ranking: str = "raw",
    mode: str = "full",
    psm_states: int = 10,
    epsilon: float = 0.01,
    phmm_states: int = 50,
    pool_size: int = 200,
    nms_iou: float = 0.5,
    pool_keep: int = 64,
    backend: str = "cpu",
) -> Dict[str, Any]:
    """The split evaluation (train on a seeded split, test on the rest), as
    ``actionspot evaluate --json``."""
    text, warns = _native.evaluate_json(
        os.fspath(dataset),
        seed,
        k,
        ranking,
        mode,
        psm_states,
        epsilon,
        phmm_states,
        pool_size,
        nms_iou,
        pool_keep,
        backend,
    )
    _warn(warns)
    return json.loads(text)
