"""A scikit-learn estimator over recordings (``pip install 'actionspot[sklearn]'``).

    from actionspot.sklearn import ActionSpotter
    est = ActionSpotter(method="combined", phmm_states=20).fit(recordings, task="peg_in_hole")
    est.predict(rec)                      # the detections of one recording
    GridSearchCV(ActionSpotter(), {"phmm_states": [10, 20]}, cv=3).fit(recordings)

The input is recordings, not an ``X`` matrix: ``X`` is a sequence of ``Recording`` (or of
``(name, Recording)`` pairs), all of one task, labelled for ``fit``; ``y`` is unused (the labels
are in the recordings). ``score`` is the F1 of the accepted detections against each
recording's own labels (``actionspot.truth``), so ``GridSearchCV`` can choose parameters
without a scorer of its own. Parameters are the keywords of ``actionspot.train`` and
``actionspot.extract``; ``get_params``/``set_params``/``clone`` come from ``BaseEstimator``.
"""

from __future__ import annotations

from typing import Any, List, Optional, Sequence, Tuple, Union

from sklearn.base import BaseEstimator

import actionspot as _asp
from actionspot import _D

__all__ = ["ActionSpotter"]


def _pairs(X: Any) -> List[Tuple[str, _asp.Recording]]:
    if isinstance(X, _asp.Recording):
        X = [X]
    if isinstance(X, (str, bytes)) or not hasattr(X, "__iter__"):
        raise TypeError(
            "X must be a sequence of actionspot.Recording (or (name, Recording) pairs), found "
            f"{type(X).__name__}"
        )
    out = []
    for k, item in enumerate(X):
        if isinstance(item, _asp.Recording):
            out.append((f"rec_{k:04}", item))
        elif isinstance(item, tuple) and len(item) == 2:
            out.append(item)
        else:
            raise TypeError(
                f"X item {k}: expected an actionspot.Recording or a (name, Recording) pair, "
                f"found {type(item).__name__}"
            )
    if not out:
        raise ValueError("X holds no recordings")
    return out


class ActionSpotter(BaseEstimator):
    """Train one model per labelled action (``fit``) and find the actions in recordings
    (``predict``), with ``actionspot.train`` and ``actionspot.extract``."""

    def __init__(
        self,
        method: str = "combined",
        task: str = "task",
        k: int = _D["k"],
        psm_states: int = _D["psm_states"],
        epsilon: float = _D["epsilon"],
        phmm_states: int = _D["phmm_states"],
        pool_size: int = _D["pool_size"],
        nms_iou: float = _D["nms_iou"],
        pool_keep: int = _D["pool_keep"],
        seed: int = _D["seed"],
        backend: str = "cpu",
    ) -> None:
        # scikit-learn's contract: store the parameters as given, validate in fit.
        self.method = method
        self.task = task
        self.k = k
        self.psm_states = psm_states
        self.epsilon = epsilon
        self.phmm_states = phmm_states
        self.pool_size = pool_size
        self.nms_iou = nms_iou
        self.pool_keep = pool_keep
        self.seed = seed
        self.backend = backend

    def _extract_options(self) -> dict:
        return dict(
            k=self.k,
            pool_size=self.pool_size,
            nms_iou=self.nms_iou,
            pool_keep=self.pool_keep,
            backend=self.backend,
            task=self.task if self.method == "decode" else None,
        )

    def fit(self, X: Any, y: Optional[Any] = None) -> "ActionSpotter":
        """Train on the labelled recordings ``X`` (one task, named ``task``); ``y`` unused."""
        self.models_ = _asp.train(
            recordings=_pairs(X),
            task=self.task,
            psm_states=self.psm_states,
            epsilon=self.epsilon,
            phmm_states=self.phmm_states,
            pool_size=self.pool_size,
            nms_iou=self.nms_iou,
            pool_keep=self.pool_keep,
            seed=self.seed,
            backend=self.backend,
        )
        self.actions_ = [m.action for m in self.models_]
        return self

    def _check_fitted(self) -> None:
        if not hasattr(self, "models_"):
            from sklearn.exceptions import NotFittedError

            raise NotFittedError("this ActionSpotter is not fitted yet: call fit first")

    def predict(
        self, X: Union[_asp.Recording, Sequence[Any]]
    ) -> Union[List[_asp.Detection], List[List[_asp.Detection]]]:
        """The accepted detections of ``method``: a list for one ``Recording``, one list
        per recording for a sequence of them."""
        self._check_fitted()
        one = isinstance(X, _asp.Recording)
        out = [
            _asp.extract(self.models_, r, self.method, **self._extract_options())
            for _, r in _pairs(X)
        ]
        return out[0] if one else out

    def score(self, X: Any, y: Optional[Any] = None) -> float:
        """F1 of the accepted detections against the recordings' own labels (hits: same
        action, one to one, IoU >= 0.5), counts summed over ``X``; ``y`` unused."""
        self._check_fitted()
        hits = false_alarms = misses = 0
        for _, r in _pairs(X):
            total = _asp.truth(self.models_, r, self.method, **self._extract_options())["total"]
            hits += total["hits"]
            false_alarms += total["false_alarms"]
            misses += total["misses"]
        return 2.0 * hits / max(2 * hits + false_alarms + misses, 1)
