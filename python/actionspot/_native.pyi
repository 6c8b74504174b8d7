# Type stubs of the Rust extension (python/src/lib.rs). The public API is actionspot/__init__.py.
from os import PathLike
from typing import List, Optional, Sequence, Tuple, Union

import numpy as np
import numpy.typing as npt

_Path = Union[str, PathLike[str]]

class Recording:
    def __init__(
        self,
        t: npt.NDArray[np.float64],
        events: npt.NDArray[np.bool_],
        xyz: npt.NDArray[np.float64],
        labels: Optional[Sequence[Optional[str]]] = None,
        channels: Optional[Sequence[Tuple[str, npt.NDArray[np.bool_]]]] = None,
    ) -> None: ...
    @staticmethod
    def load(path: _Path) -> Recording: ...
    @staticmethod
    def load_parquet(path: _Path) -> List[Tuple[str, Recording]]: ...
    @staticmethod
    def from_csv(text: str, name: str = "<string>") -> Recording: ...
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
    def channels(self) -> List[Tuple[str, npt.NDArray[np.bool_]]]: ...

class Model:
    @staticmethod
    def from_json(text: str, name: str = "<string>") -> Model: ...
    def to_json(self) -> str: ...
    def rel_path(self) -> str: ...
    @property
    def task(self) -> str: ...
    @property
    def action(self) -> str: ...
    @property
    def min_len(self) -> int: ...
    @property
    def max_len(self) -> int: ...

class Stream:
    def __init__(
        self,
        models: Sequence[Model],
        method: str = "joint",
        task: Optional[str] = None,
        period: float = ...,
        psm_per_block: int = 8,
        pool_size: int = 200,
        nms_iou: float = 0.5,
        pool_keep: int = 64,
        backend: str = "cpu",
    ) -> None: ...
    def push(
        self,
        t: npt.NDArray[np.float64],
        events: npt.NDArray[np.bool_],
        xyz: npt.NDArray[np.float64],
    ) -> str: ...
    def finish(self) -> str: ...
    def provisional(self) -> str: ...
    @property
    def open_hypotheses(self) -> int: ...
    def __len__(self) -> int: ...

def load_models(path: _Path) -> List[Model]: ...
def train(
    dataset: Optional[_Path],
    recordings: Optional[Sequence[Tuple[str, Recording]]],
    task: Optional[str],
    psm_states: int = 10,
    epsilon: float = 0.01,
    phmm_states: int = 50,
    pool_size: int = 200,
    nms_iou: float = 0.5,
    pool_keep: int = 64,
    seed: int = 2014,
    backend: str = "cpu",
    calibrate_shift: bool = False,
    duration_spread: float = 0.0,
    subject_folds: bool = False,
    score_norm: bool = False,
    phase: Optional[str] = None,
) -> Tuple[List[Model], List[str]]: ...
def extract_json(
    models: Sequence[Model],
    recording: Recording,
    method: str = "combined",
    k: int = 30,
    task: Optional[str] = None,
    min_len: Optional[int] = None,
    max_len: Optional[int] = None,
    pool_size: int = 200,
    nms_iou: float = 0.5,
    pool_keep: int = 64,
    backend: str = "cpu",
    candidates: bool = False,
    truth: bool = False,
    adapt: Optional[str] = None,
) -> str: ...
def check_extract(
    method: str, k: int, task: Optional[str], pool_size: int, nms_iou: float, pool_keep: int
) -> None: ...
def search_json(
    model: Model,
    recording: Recording,
    k: int = 30,
    min_len: Optional[int] = None,
    max_len: Optional[int] = None,
    backend: str = "cpu",
) -> str: ...
def score_json(
    model: Model, recording: Recording, start: Optional[int] = None, end: Optional[int] = None
) -> str: ...
def evaluate_json(
    dataset: _Path,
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
) -> Tuple[str, List[str]]: ...
