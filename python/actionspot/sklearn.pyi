# Type stubs of actionspot/sklearn.py.
from typing import Any, List, Optional, Sequence, Union

from sklearn.base import BaseEstimator

from . import Detection, Recording

class ActionSpotter(BaseEstimator):
    method: str
    task: str
    k: int
    psm_states: int
    epsilon: float
    phmm_states: int
    pool_size: int
    nms_iou: float
    pool_keep: int
    seed: int
    backend: str
    def __init__(
        self,
        method: str = "combined",
        task: str = "task",
        k: int = ...,
        psm_states: int = ...,
        epsilon: float = ...,
        phmm_states: int = ...,
        pool_size: int = ...,
        nms_iou: float = ...,
        pool_keep: int = ...,
        seed: int = ...,
        backend: str = "cpu",
    ) -> None: ...
    def fit(self, X: Any, y: Optional[Any] = None) -> ActionSpotter: ...
    def predict(
        self, X: Union[Recording, Sequence[Any]]
    ) -> Union[List[Detection], List[List[Detection]]]: ...
    def score(self, X: Any, y: Optional[Any] = None) -> float: ...
