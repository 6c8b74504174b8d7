from os import PathLike
from typing import Any, Dict, List, Optional, Sequence, Tuple, Union

from . import Model

COLUMNS: Tuple[str, ...]

class Batch:
    rows: List[Dict[str, Any]]
    failures: List[Dict[str, str]]
    def __init__(
        self, rows: List[Dict[str, Any]] = ..., failures: List[Dict[str, str]] = ...
    ) -> None: ...
    @property
    def ok(self) -> bool: ...
    def to_pandas(self) -> Any: ...

def extract_many(
    paths: Sequence[Union[str, PathLike[str]]],
    models: Union[str, PathLike[str], Sequence[Model]],
    client: Optional[Any] = None,
    method: str = "combined",
    **options: Any,
) -> Batch: ...
