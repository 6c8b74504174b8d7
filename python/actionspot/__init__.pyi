# Type stubs of the public API (actionspot/__init__.py), for editors and type checkers.
from dataclasses import dataclass
from os import PathLike
from typing import Any, Dict, List, Optional, Sequence, Tuple, Union

import numpy as np
import numpy.typing as npt

from ._native import Model as Model

_Path = Union[str, PathLike[str]]

class Recording:
    def __init__(
        self,
        t: npt.ArrayLike,
        events: npt.ArrayLike,
        xyz: npt.ArrayLike,
        labels: Optional[Sequence[Optional[str]]] = None,
        channels: Optional[Dict[str, npt.ArrayLike]] = None,
    ) -> None: ...
    @classmethod
    def load(cls, path: _Path) -> Recording: ...
    @classmethod
    def from_parquet(cls, path: _Path) -> Recording: ...
    @classmethod
    def from_dataframe(cls, df: Any) -> Recording: ...
    def to_dataframe(self) -> Any: ...
    @classmethod
    def from_csv(cls, text: str, name: str = "<string>") -> Recording: ...
    def to_csv(self) -> str: ...
    def __len__(self) -> int: ...
    @property
    def t(self) -> npt.NDArray[np.float64]: ...
    @property
    def events(self) -> npt.NDArray[np.bool_]: ...
    @property
    def xyz(self) -> npt.NDArray[np.float64]: ...
    @property
    def labels(self) -> List[Optional[str]]: ...
    @property
    def channels(self) -> Dict[str, npt.NDArray[np.bool_]]: ...

def recordings_from_dataframe(df: Any) -> List[Tuple[str, Recording]]: ...
def recordings_from_parquet(path: _Path) -> List[Tuple[str, Recording]]: ...
def load_models(path: _Path) -> List[Model]: ...

@dataclass(frozen=True)
class Detection:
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
    channel_score: Optional[float] = None
    confidence: Optional[float] = None
    decided: Optional[int] = None
    decided_s: Optional[float] = None
    def as_dict(self) -> Dict[str, Any]: ...

class Stream:
    def __init__(
        self,
        models: Union[Model, Sequence[Model], _Path],
        method: str = "joint",
        *,
        task: Optional[str] = None,
        period: float = ...,
        psm_per_block: int = 8,
        pool_size: int = 200,
        nms_iou: float = 0.5,
        pool_keep: int = 64,
        backend: str = "cpu",
    ) -> None: ...
    def push(self, t: Any, events: Any, xyz: Any) -> List[Detection]: ...
    def finish(self) -> List[Detection]: ...
    def provisional(self) -> List[Detection]: ...
    @property
    def open_hypotheses(self) -> int: ...
    def __len__(self) -> int: ...

@dataclass(frozen=True)
class Candidate:
    start: int
    end: int
    score: float

def save_models(models: Sequence[Model], out: _Path) -> List[str]: ...
def train(
    dataset: Optional[_Path] = None,
    *,
    recordings: Optional[Sequence[Tuple[str, Recording]]] = None,
    task: Optional[str] = None,
    psm_states: int = ...,
    epsilon: float = ...,
    phmm_states: int = ...,
    pool_size: int = ...,
    nms_iou: float = ...,
    pool_keep: int = ...,
    seed: int = ...,
    backend: str = "cpu",
    calibrate_shift: bool = False,
    duration_spread: float = 0.0,
    subject_folds: bool = False,
    score_norm: bool = False,
    phase: str = ...,
) -> List[Model]: ...
def extract(
    models: Union[Model, Sequence[Model], _Path],
    recording: Union[Recording, _Path],
    method: str = "combined",
    *,
    k: int = ...,
    task: Optional[str] = None,
    min_len: Optional[int] = None,
    max_len: Optional[int] = None,
    pool_size: int = ...,
    nms_iou: float = ...,
    pool_keep: int = ...,
    backend: str = "cpu",
    candidates: bool = False,
    as_frame: bool = False,
    adapt: Union[bool, str, None] = None,
) -> Any: ...
def truth(
    models: Union[Model, Sequence[Model], _Path],
    recording: Union[Recording, _Path],
    method: str = "combined",
    *,
    k: int = ...,
    task: Optional[str] = None,
    pool_size: int = ...,
    nms_iou: float = ...,
    pool_keep: int = ...,
    backend: str = "cpu",
) -> Dict[str, Any]: ...
def detections_frame(detections: Sequence[Detection]) -> Any: ...
def search(
    model: Model,
    recording: Union[Recording, _Path],
    *,
    k: int = ...,
    min_len: Optional[int] = None,
    max_len: Optional[int] = None,
    backend: str = "cpu",
) -> List[Candidate]: ...
def score(
    model: Model,
    recording: Union[Recording, _Path],
    start: Optional[int] = None,
    end: Optional[int] = None,
) -> Dict[str, Any]: ...
def evaluate(
    dataset: _Path,
    *,
    seed: int = ...,
    k: int = ...,
    ranking: str = "raw",
    mode: str = "full",
    psm_states: int = ...,
    epsilon: float = ...,
    phmm_states: int = ...,
    pool_size: int = ...,
    nms_iou: float = ...,
    pool_keep: int = ...,
    backend: str = "cpu",
) -> Dict[str, Any]: ...
