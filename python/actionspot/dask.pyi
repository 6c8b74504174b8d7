from os import PathLike
from typing import Any, Dict, List, Optional, Sequence, Tuple, Union

from . import Model

COLUMNS: Tuple[str, ...]

def extract_many(
    paths: Sequence[Union[str, PathLike[str]]],
    models: Union[str, PathLike[str], Sequence[Model]],
    client: Optional[Any] = None,
    method: str = "combined",
    **options: Any,
) -> List[Dict[str, Any]]: ...
