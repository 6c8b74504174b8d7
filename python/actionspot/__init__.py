"""actionspot: find known manipulation actions in long observations (PSM + PHMM), from Python.

The engine is the Rust library the ``actionspot`` CLI is built on; every function here calls
the same code the CLI does and returns what the CLI's ``--json`` prints, as plain Python
objects. A bad value raises ``ValueError`` with the message the CLI prints, a wrong type
``TypeError``, a missing or unreadable file ``OSError``; nothing is converted silently. The GIL
is released while the engine computes, so threads and Dask workers run in parallel.

    import numpy as np, actionspot as asp
    rec = asp.Recording(t, events, xyz)            # numpy arrays, validated
    models = asp.load_models("models")             # or asp.train(dataset="data")
    for d in asp.extract(models, rec, method="all"):
        print(d.task, d.action, d.start_s, d.end_s, d.score)
"""

from __future__ import annotations

import json
import numbers
import os
import warnings as _warnings
from dataclasses import dataclass, asdict
from typing import Any, Dict, Iterable, List, Optional, Sequence, Tuple, Union

import numpy as np

from . import _native
from ._native import Model

# Every keyword default below, from the library's one definition of each (`extract::defaults`).
_D: Dict[str, Any] = json.loads(_native.defaults_json())
from ._native import load_models as _load_models

__all__ = [
    "Recording",
    "Model",
    "Detection",
    "Candidate",
    "Stream",
    "recordings_from_parquet",
    "recordings_from_dataframe",
    "load_models",
    "save_models",
    "train",
    "extract",
    "search",
    "score",
    "evaluate",
    "truth",
    "detections_frame",
]

PathLike = Union[str, "os.PathLike[str]"]


def _real_array(name: str, x: Any) -> np.ndarray:
    """``x`` as float64, refusing what would lose information or is not a number (``TypeError``):
    complex values (the imaginary part would be dropped), strings, objects, booleans."""
    a = np.asarray(x)
    if a.dtype.kind == "c":
        raise TypeError(f"`{name}` is complex ({a.dtype}); expected real numbers")
    if a.dtype.kind not in "iuf":
        raise TypeError(f"`{name}` must hold real numbers, found dtype {a.dtype}")
    return np.ascontiguousarray(a, dtype=np.float64)


def _flags(name: str, x: Any) -> np.ndarray:
    ev = np.asarray(x)
    if ev.ndim != 1:
        raise ValueError(f"`{name}` must be 1-dimensional, found shape {ev.shape}")
    if ev.dtype == np.bool_:
        return np.ascontiguousarray(ev)
    if ev.dtype.kind not in "iuf":
        raise TypeError(f"`{name}` must hold 0/1 or booleans, found dtype {ev.dtype}")
    bad = np.flatnonzero((ev != 0) & (ev != 1))
    if bad.size:
        k = int(bad[0])
        raise ValueError(f"`{name}` sample {k}: expected 0 or 1, found {ev[k].item()!r}")
    return np.ascontiguousarray(ev.astype(np.bool_))


def _events(events: Any) -> np.ndarray:
    return _flags("events", events)


def _labels(labels: Any) -> Optional[List[Optional[str]]]:
    if labels is None:
        return None
    if isinstance(labels, (str, bytes)):
        raise TypeError("`labels` must be a sequence of str or None, one per sample, not a string")
    out: List[Optional[str]] = []
    for k, l in enumerate(labels):
        if l is None or l == "":
            out.append(None)
        elif isinstance(l, str):
            out.append(str(l))
        else:
            raise TypeError(
                f"`labels` sample {k}: expected str or None, found {type(l).__name__}"
            )
    return out


def _count(name: str, v: Any, optional: bool = False) -> Optional[int]:
    """A whole-number keyword as an int; its range is the library's (checked there)."""
    if v is None and optional:
        return None
    if isinstance(v, bool) or not isinstance(v, numbers.Integral):
        raise TypeError(f"`{name}` must be an int, found {type(v).__name__}")
    v = int(v)
    if v < 0:
        raise ValueError(f"`{name}` must not be negative, found {v}")
    if v >= 2**64:
        raise ValueError(f"`{name}` is too large: {v}")
    return v


def _real(name: str, v: Any) -> float:
    if isinstance(v, bool) or not isinstance(v, numbers.Real):
        raise TypeError(f"`{name}` must be a real number, found {type(v).__name__}")
    return float(v)


def _bool(name: str, v: Any) -> bool:
    if not isinstance(v, bool):
        raise TypeError(f"`{name}` must be a bool, found {type(v).__name__}")
    return v


def _str(name: str, v: Any, optional: bool = False) -> Optional[str]:
    if v is None and optional:
        return None
    if not isinstance(v, str):
        raise TypeError(f"`{name}` must be a str, found {type(v).__name__}")
    return v


def _path(name: str, v: Any) -> str:
    if not isinstance(v, (str, os.PathLike)):
        raise TypeError(f"`{name}` must be a path (str or os.PathLike), found {type(v).__name__}")
    return os.fspath(v)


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
        channels: Optional[Dict[str, Any]] = None,
    ) -> None:
        t = _real_array("t", t)
        if t.ndim != 1:
            raise ValueError(f"`t` must be 1-dimensional, found shape {t.shape}")
        xyz = _real_array("xyz", xyz)
        if xyz.ndim != 2:
            raise ValueError(f"`xyz` must be n x 3, found shape {xyz.shape}")
        chans = None
        if channels is not None:
            if not isinstance(channels, dict):
                raise TypeError(
                    f"`channels` must be a dict of name -> 0/1 array, found {type(channels).__name__}"
                )
            chans = [
                (_str("channels", n), _flags(f"channels[{n!r}]", v)) for n, v in channels.items()
            ]
        self._native = _native.Recording(t, _events(events), xyz, _labels(labels), chans)

    @classmethod
    def _wrap(cls, native: "_native.Recording") -> "Recording":
        r = cls.__new__(cls)
        r._native = native
        return r

    @classmethod
    def load(cls, path: PathLike) -> "Recording":
        """Load a recording file: CSV (columns ``t,event,x,y,z[,label][,event:<name>]``) or a
        ``.parquet`` file of one recording with the same columns."""
        return cls._wrap(_native.Recording.load(_path("path", path)))

    @classmethod
    def from_parquet(cls, path: PathLike) -> "Recording":
        """The one recording of a Parquet file (docs/data-format.md); a long table whose
        ``recording`` column names several is refused: see ``recordings_from_parquet``."""
        all_ = recordings_from_parquet(path)
        if len(all_) != 1:
            raise ValueError(
                f"{os.fspath(path)}, field `recording`: holds {len(all_)} recordings; one is "
                "expected (actionspot.recordings_from_parquet reads them all)"
            )
        return all_[0][1]

    @classmethod
    def from_dataframe(cls, df: Any) -> "Recording":
        """One recording from a ``pandas.DataFrame`` with the CSV's column names (``t``,
        ``event``, ``x``, ``y``, ``z``, optional ``label`` and ``event:<name>``; others are
        ignored). A frame holding several recordings (``recording`` column): see
        ``recordings_from_dataframe``."""
        if "recording" in getattr(df, "columns", ()):
            n = df["recording"].nunique(dropna=False)
            if n != 1:
                raise ValueError(
                    f"the frame holds {n} recordings (column `recording`); one is expected: "
                    "use actionspot.recordings_from_dataframe"
                )
        return _from_frame(df)

    def to_dataframe(self) -> Any:
        """The recording as a ``pandas.DataFrame`` with the CSV's columns (``label`` None
        where unlabelled); ``Recording.from_dataframe`` reads it back."""
        pd = _pandas()
        cols: Dict[str, Any] = {"t": self.t, "event": self.events.astype(np.int8)}
        for name, bits in self.channels.items():
            cols["event:" + name] = bits.astype(np.int8)
        xyz = self.xyz
        cols.update(x=xyz[:, 0], y=xyz[:, 1], z=xyz[:, 2], label=self.labels)
        return pd.DataFrame(cols)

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

    @property
    def channels(self) -> Dict[str, np.ndarray]:
        """Event channels (the CSV's ``event:<name>`` columns): name -> bool array."""
        return dict(self._native.channels)

    def __repr__(self) -> str:
        return repr(self._native)


def _pandas() -> Any:
    try:
        import pandas as pd
    except ImportError as e:  # pragma: no cover - depends on the environment
        raise ImportError(
            "this needs pandas: pip install 'actionspot[pandas]' (or pandas)"
        ) from e
    return pd


_REQUIRED = ("t", "event", "x", "y", "z")


def _from_frame(df: Any) -> Recording:
    pd = _pandas()
    if not isinstance(df, pd.DataFrame):
        raise TypeError(f"expected a pandas.DataFrame, found {type(df).__name__}")
    cols = [str(c) for c in df.columns]
    for c in _REQUIRED:
        n = cols.count(c)
        if n != 1:
            what = "is missing" if n == 0 else "appears more than once"
            raise ValueError(f"column `{c}` {what} (columns: {', '.join(cols)[:200]})")

    def real(c: str) -> np.ndarray:
        s = df[c]
        if s.isna().any():
            k = int(np.flatnonzero(s.isna().to_numpy())[0])
            raise ValueError(f"column `{c}` row {k}: missing value")
        try:
            return _real_array(c, s.to_numpy())
        except TypeError as e:
            raise TypeError(f"column {e}") from None

    def flags(c: str) -> np.ndarray:
        s = df[c]
        if s.isna().any():
            k = int(np.flatnonzero(s.isna().to_numpy())[0])
            raise ValueError(f"column `{c}` row {k}: missing value")
        return _flags(c, s.to_numpy())

    xyz = np.column_stack([real("x"), real("y"), real("z")])
    labels = None
    if "label" in cols:
        labels = [l if isinstance(l, str) or not pd.isna(l) else None
                  for l in df["label"].tolist()]
    chans = {c[len("event:"):]: flags(c) for c in cols if c.startswith("event:")}
    return Recording(real("t"), flags("event"), xyz, labels, chans or None)


def recordings_from_dataframe(df: Any) -> List[Tuple[str, Recording]]:
    """A long table of many recordings (column ``recording`` naming each row's), as
    ``[(name, Recording), ...]`` in order of first appearance (``train(recordings=...)``
    takes it as it is). Without a ``recording`` column, the frame is one recording
    named ``"recording"``."""
    pd = _pandas()
    if not isinstance(df, pd.DataFrame):
        raise TypeError(f"expected a pandas.DataFrame, found {type(df).__name__}")
    if "recording" not in df.columns:
        return [("recording", _from_frame(df))]
    if df["recording"].isna().any():
        k = int(np.flatnonzero(df["recording"].isna().to_numpy())[0])
        raise ValueError(f"column `recording` row {k}: missing value")
    out = []
    for name, part in df.groupby("recording", sort=False):
        if not isinstance(name, str):
            raise TypeError(f"column `recording`: expected str names, found {type(name).__name__}")
        try:
            out.append((name, _from_frame(part)))
        except (TypeError, ValueError) as e:
            raise type(e)(f"recording {name!r}: {e}") from None
    return out


def recordings_from_parquet(path: PathLike) -> List[Tuple[str, Recording]]:
    """The recordings of a Parquet file (docs/data-format.md), ``[(name, Recording), ...]``: one
    per distinct value of its ``recording`` column, in order of first appearance, or the
    one recording (named after the file) of a file without that column."""
    return [
        (n, Recording._wrap(r)) for n, r in _native.Recording.load_parquet(_path("path", path))
    ]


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
    #: ``joint`` only: the calibrated probability that the detection is a true occurrence.
    confidence: Optional[float] = None
    #: ``Stream`` only: the sample whose arrival made the detection final, and its time (s).
    decided: Optional[int] = None
    decided_s: Optional[float] = None

    def as_dict(self) -> Dict[str, Any]:
        return asdict(self)


@dataclass(frozen=True)
class Candidate:
    """One PSM window of ``search`` (the CLI's ``search --json`` ``candidates``)."""

    start: int
    end: int
    score: float


def load_models(path: PathLike) -> List[Model]:
    """A model file or a models directory (``<dir>/<task>/<action>.json``), as ``--models``
    takes; ``FileNotFoundError`` (an ``OSError``) when it does not exist."""
    return _load_models(_path("path", path))


def _warn(messages: Iterable[str]) -> None:
    for m in messages:
        _warnings.warn(m, stacklevel=3)


def save_models(models: Sequence[Model], out: PathLike) -> List[str]:
    """Write models as the CLI's ``train --out`` does (``<out>/<task>/<action>.json``). Their
    names were checked where they entered (training or the model file), so every path stays
    inside ``out``."""
    out = _path("out", out)
    models = _model_list(models)
    paths = []
    for m in models:
        p = os.path.join(out, m.rel_path())
        os.makedirs(os.path.dirname(p), exist_ok=True)
        tmp = p + ".tmp"
        with open(tmp, "w", encoding="utf-8") as f:
            f.write(m.to_json())
        os.replace(tmp, p)
        paths.append(p)
    return paths


def _model_list(models: Any) -> List[Model]:
    if isinstance(models, Model):
        return [models]
    if isinstance(models, (str, bytes)) or not isinstance(models, Iterable):
        raise TypeError(f"`models` must be Models or a path, found {type(models).__name__}")
    out = list(models)
    for k, m in enumerate(out):
        if not isinstance(m, Model):
            raise TypeError(f"`models` item {k}: expected a Model, found {type(m).__name__}")
    return out


def _named_recordings(recordings: Any) -> List[Tuple[str, "_native.Recording"]]:
    if isinstance(recordings, (str, bytes, Recording)) or not isinstance(recordings, Iterable):
        raise TypeError(
            "`recordings` must be a sequence of (name, Recording) pairs, found "
            f"{type(recordings).__name__}"
        )
    out = []
    for k, item in enumerate(recordings):
        if not (isinstance(item, tuple) and len(item) == 2):
            raise TypeError(
                f"`recordings` item {k}: expected a (name, Recording) pair, found "
                f"{type(item).__name__}"
            )
        name, rec = item
        if not isinstance(name, str):
            raise TypeError(f"`recordings` item {k}: the name must be a str, found {type(name).__name__}")
        if not isinstance(rec, Recording):
            raise TypeError(
                f"`recordings` item {k} ({name!r}): expected a Recording, found {type(rec).__name__}"
            )
        out.append((name, rec._native))
    return out


def train(
    dataset: Optional[PathLike] = None,
    *,
    recordings: Optional[Sequence[Tuple[str, Recording]]] = None,
    task: Optional[str] = None,
    psm_states: int = _D["psm_states"],
    epsilon: float = _D["epsilon"],
    phmm_states: int = _D["phmm_states"],
    pool_size: int = _D["pool_size"],
    nms_iou: float = _D["nms_iou"],
    pool_keep: int = _D["pool_keep"],
    seed: int = _D["seed"],
    backend: str = "cpu",
    calibrate_shift: bool = False,
    duration_spread: float = 0.0,
    subject_folds: bool = False,
    score_norm: bool = False,
    phase: str = _D["phase"],
) -> List[Model]:
    """Train calibrated models, as ``actionspot train`` (the same library call, so the same
    model files): from a dataset directory (``<root>/<task>/<recording>.csv`` or
    ``.parquet``; all tasks or ``task``), or from in-memory ``recordings``
    (``[(name, Recording), ...]``, labelled) of one ``task``. With two or more tasks each is
    the others' negatives: every model gets the open-world calibration that joint decoding
    (``method="joint"``) and the open-world verifier (``method="open"``) read.

    ``phase`` is ``train --phase``: ``"uniform"`` (Eq. 2) or ``"dtw"`` (Section 3.3; the
    search still maps windows uniformly, so dtw models are for analysis).

    For models to run on other people: ``calibrate_shift``, ``duration_spread``,
    ``subject_folds`` and ``score_norm`` are ``train --calibrate-shift``,
    ``--duration-spread``, ``--subject-folds`` and ``--score-norm`` (docs/generalise.md,
    "A person the models never saw")."""
    models, warns = _native.train(
        None if dataset is None else _path("dataset", dataset),
        None if recordings is None else _named_recordings(recordings),
        _str("task", task, optional=True),
        _count("psm_states", psm_states),
        _real("epsilon", epsilon),
        _count("phmm_states", phmm_states),
        _count("pool_size", pool_size),
        _real("nms_iou", nms_iou),
        _count("pool_keep", pool_keep),
        _count("seed", seed),
        _str("backend", backend),
        _bool("calibrate_shift", calibrate_shift),
        _real("duration_spread", duration_spread),
        _bool("subject_folds", subject_folds),
        _bool("score_norm", score_norm),
        _str("phase", phase),
    )
    _warn(warns)
    return models


def _models(models: Union[Model, Sequence[Model], PathLike]) -> List[Model]:
    if isinstance(models, (str, os.PathLike)):
        return load_models(os.fspath(models))
    return _model_list(models)


def _recording(recording: Union[Recording, PathLike]) -> "_native.Recording":
    if isinstance(recording, Recording):
        return recording._native
    return _native.Recording.load(_path("recording", recording))


def _extract_native(models, recording, method, k, task, min_len, max_len, pool_size, nms_iou,
                    pool_keep, backend, candidates, truth, adapt=None) -> str:
    if not isinstance(candidates, bool):
        raise TypeError(f"`candidates` must be a bool, found {type(candidates).__name__}")
    if adapt is True:
        adapt = "both"
    elif adapt is False:
        adapt = None
    return _native.extract_json(
        _models(models),
        _recording(recording),
        _str("method", method),
        _count("k", k),
        _str("task", task, optional=True),
        _count("min_len", min_len, optional=True),
        _count("max_len", max_len, optional=True),
        _count("pool_size", pool_size),
        _real("nms_iou", nms_iou),
        _count("pool_keep", pool_keep),
        _str("backend", backend),
        candidates,
        truth,
        _str("adapt", adapt, optional=True),
    )


def _check_extract_options(
    method: str = "combined",
    *,
    k: int = _D["k"],
    task: Optional[str] = None,
    min_len: Optional[int] = None,
    max_len: Optional[int] = None,
    pool_size: int = _D["pool_size"],
    nms_iou: float = _D["nms_iou"],
    pool_keep: int = _D["pool_keep"],
    backend: str = "cpu",
    candidates: bool = False,
) -> None:
    """``extract``'s keyword checks without a recording (``TypeError``/``ValueError``)."""
    if not isinstance(candidates, bool):
        raise TypeError(f"`candidates` must be a bool, found {type(candidates).__name__}")
    _str("backend", backend)
    _count("min_len", min_len, optional=True)
    _count("max_len", max_len, optional=True)
    _native.check_extract(
        _str("method", method),
        _count("k", k),
        _str("task", task, optional=True),
        _count("pool_size", pool_size),
        _real("nms_iou", nms_iou),
        _count("pool_keep", pool_keep),
    )


def extract(
    models: Union[Model, Sequence[Model], PathLike],
    recording: Union[Recording, PathLike],
    method: str = "combined",
    *,
    k: int = _D["k"],
    task: Optional[str] = None,
    min_len: Optional[int] = None,
    max_len: Optional[int] = None,
    pool_size: int = _D["pool_size"],
    nms_iou: float = _D["nms_iou"],
    pool_keep: int = _D["pool_keep"],
    backend: str = "cpu",
    candidates: bool = False,
    as_frame: bool = False,
    adapt: Union[bool, str, None] = None,
) -> Any:
    """Detections of ``method`` (``paper``, ``paper_mean``, ``psm_only``, ``diverse``,
    ``combined``, ``all``, ``decode`` with ``task``, ``open``, ``joint``), as ``actionspot
    extract --json``: the accepted ones; ``candidates=True`` adds the rejected best windows
    (``accepted=False``), as ``--candidates``. ``as_frame=True`` returns a
    ``pandas.DataFrame`` (one row per detection, the ``Detection`` fields as columns).
    ``adapt`` (``True`` or ``"both"``, ``"shift"``, ``"tempo"``) adapts to the recording first,
    as ``extract --adapt``: an option that did not help a new person on the ZED people
    (docs/generalise.md)."""
    text = _extract_native(models, recording, method, k, task, min_len, max_len, pool_size,
                           nms_iou, pool_keep, backend, candidates, False, adapt)
    dets = [Detection(**d) for d in json.loads(text)]
    return detections_frame(dets) if as_frame else dets


def _stream_chunk(t: Any, events: Any, xyz: Any) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One chunk of samples as the arrays the engine takes: ``t`` 1-D float64, ``events`` 1-D
    bool (0/1 accepted), ``xyz`` n x 3 float64 (an empty chunk may be given as ``[]``)."""
    t = _real_array("t", t)
    if t.ndim != 1:
        raise ValueError(f"`t` must be 1-dimensional, found shape {t.shape}")
    ev = _events(events)
    xyz = _real_array("xyz", xyz)
    if xyz.size == 0 and xyz.ndim == 1:
        xyz = xyz.reshape(0, 3)
    if xyz.ndim != 2 or xyz.shape[1] != 3:
        raise ValueError(f"`xyz` must be n x 3 (x, y, z per sample), found shape {xyz.shape}")
    for name, n in (("events", ev.shape[0]), ("xyz", xyz.shape[0])):
        if n != t.shape[0]:
            raise ValueError(f"`{name}` has {n} samples, `t` has {t.shape[0]}")
    return t, ev, xyz


def _finals(text: str) -> List[Detection]:
    return [Detection(**d) for d in json.loads(text)]


class Stream:
    """Live extraction, as ``actionspot watch``: push samples in chunks of any size as they
    are recorded; each ``push`` returns the detections that became final (no later sample
    can change them), with ``decided`` (the sample that made each final) and ``decided_s``.
    After ``finish()``, the detections returned together are those ``extract`` finds in the
    whole observation with ``psm_per_block`` proposals per block and ``period`` as the
    sample period of joint decoding (``actionspot extract --psm-per-block 8 --period S``).

        s = asp.Stream(models, method="joint")
        for t, ev, xyz in chunks:          # numpy arrays or lists
            for d in s.push(t, ev, xyz):
                print(d.task, d.action, d.start_s, d.end_s, d.decided_s)
        rest = s.finish()

    ``method``: ``all``, ``decode`` (with ``task``), ``open`` or ``joint`` (the methods
    answering one window per model for the whole observation cannot stream and are refused).
    The GIL is released while a chunk is scored."""

    __slots__ = ("_native",)

    def __init__(
        self,
        models: Union[Model, Sequence[Model], PathLike],
        method: str = "joint",
        *,
        task: Optional[str] = None,
        period: float = 1.0 / 30.0,
        psm_per_block: int = 8,
        pool_size: int = 200,
        nms_iou: float = 0.5,
        pool_keep: int = 64,
        backend: str = "cpu",
    ) -> None:
        self._native = _native.Stream(
            _models(models),
            _str("method", method),
            _str("task", task, optional=True),
            _real("period", period),
            _count("psm_per_block", psm_per_block),
            _count("pool_size", pool_size),
            _real("nms_iou", nms_iou),
            _count("pool_keep", pool_keep),
            _str("backend", backend),
        )

    def push(self, t: Any, events: Any, xyz: Any) -> List[Detection]:
        """Append samples (``t`` strictly increasing after the last pushed, ``events`` 0/1,
        ``xyz`` n x 3) and return the detections that became final. A defective chunk raises
        ``ValueError`` naming the field and sample and leaves the stream as it was."""
        return _finals(self._native.push(*_stream_chunk(t, events, xyz)))

    def finish(self) -> List[Detection]:
        """The end of the stream: every detection not yet final. ``push`` is refused after."""
        return _finals(self._native.finish())

    def provisional(self) -> List[Detection]:
        """The current best guess for what is not final yet (may change with later samples)."""
        return _finals(self._native.provisional())

    @property
    def open_hypotheses(self) -> int:
        """Windows held that are not final yet."""
        return self._native.open_hypotheses

    def __len__(self) -> int:
        return len(self._native)

    def __repr__(self) -> str:
        return f"Stream({len(self)} samples, {self.open_hypotheses} open hypotheses)"


def truth(
    models: Union[Model, Sequence[Model], PathLike],
    recording: Union[Recording, PathLike],
    method: str = "combined",
    *,
    k: int = _D["k"],
    task: Optional[str] = None,
    pool_size: int = _D["pool_size"],
    nms_iou: float = _D["nms_iou"],
    pool_keep: int = _D["pool_keep"],
    backend: str = "cpu",
) -> Dict[str, Any]:
    """The accepted detections of ``method`` scored against the recording's own labels, as
    ``actionspot extract --truth --json`` prints under ``truth``: per model ``actions`` (hits,
    false alarms, misses at IoU >= 0.5) and their ``total`` (with precision, recall, F1)."""
    text = _extract_native(models, recording, method, k, task, None, None, pool_size, nms_iou,
                           pool_keep, backend, False, True)
    return json.loads(text)["truth"]


def detections_frame(detections: Sequence[Detection]) -> Any:
    """Detections as a ``pandas.DataFrame``, one row each, the ``Detection`` fields as
    columns (in that order; an empty frame keeps the columns)."""
    pd = _pandas()
    cols = list(Detection.__dataclass_fields__)
    return pd.DataFrame([d.as_dict() for d in detections], columns=cols)


def search(
    model: Model,
    recording: Union[Recording, PathLike],
    *,
    k: int = _D["k"],
    min_len: Optional[int] = None,
    max_len: Optional[int] = None,
    backend: str = "cpu",
) -> List[Candidate]:
    """The K best PSM windows (the paper's first stage), as ``actionspot search --json``."""
    if not isinstance(model, Model):
        raise TypeError(f"`model` must be a Model, found {type(model).__name__}")
    text = _native.search_json(
        model,
        _recording(recording),
        _count("k", k),
        _count("min_len", min_len, optional=True),
        _count("max_len", max_len, optional=True),
        _str("backend", backend),
    )
    return [Candidate(**c) for c in json.loads(text)]


def score(
    model: Model,
    recording: Union[Recording, PathLike],
    start: Optional[int] = None,
    end: Optional[int] = None,
) -> Dict[str, Any]:
    """PSM and PHMM log-likelihoods of samples ``start..=end``, as ``actionspot score --json``."""
    if not isinstance(model, Model):
        raise TypeError(f"`model` must be a Model, found {type(model).__name__}")
    return json.loads(
        _native.score_json(
            model,
            _recording(recording),
            _count("start", start, optional=True),
            _count("end", end, optional=True),
        )
    )


def evaluate(
    dataset: PathLike,
    *,
    seed: int = _D["seed"],
    k: int = _D["k"],
    ranking: str = "raw",
    mode: str = "full",
    psm_states: int = _D["psm_states"],
    epsilon: float = _D["epsilon"],
    phmm_states: int = _D["phmm_states"],
    pool_size: int = _D["pool_size"],
    nms_iou: float = _D["nms_iou"],
    pool_keep: int = _D["pool_keep"],
    backend: str = "cpu",
) -> Dict[str, Any]:
    """The split evaluation (train on a seeded split, test on the rest), as
    ``actionspot evaluate --json``."""
    text, warns = _native.evaluate_json(
        _path("dataset", dataset),
        _count("seed", seed),
        _count("k", k),
        _str("ranking", ranking),
        _str("mode", mode),
        _count("psm_states", psm_states),
        _real("epsilon", epsilon),
        _count("phmm_states", phmm_states),
        _count("pool_size", pool_size),
        _real("nms_iou", nms_iou),
        _count("pool_keep", pool_keep),
        _str("backend", backend),
    )
    _warn(warns)
    return json.loads(text)
