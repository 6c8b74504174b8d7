"""actionspot.sklearn.ActionSpotter: a scikit-learn estimator over recordings. sklearn's own
checks of the parameter protocol run on it; the checks that feed an X matrix do not apply (the
input is recordings, see docs/python.md). Skipped, saying so, without scikit-learn
(scripts/ci-python.sh installs it)."""

import pytest

import actionspot as asp
from conftest import PHMM_STATES, TASK, task_recordings

pytest.importorskip("sklearn", reason="scikit-learn is not installed: pip install 'actionspot[sklearn]'")
from sklearn.base import clone  # noqa: E402
from sklearn.model_selection import GridSearchCV  # noqa: E402
from sklearn.pipeline import Pipeline  # noqa: E402
from sklearn.utils import estimator_checks as ec  # noqa: E402

from actionspot.sklearn import ActionSpotter  # noqa: E402


def recordings():
    # Six recordings keep the grid search's five trainings quick.
    return [(p.stem, asp.Recording.load(p)) for p in task_recordings()[:6]]


@pytest.mark.parametrize("check", [
    ec.check_no_attributes_set_in_init,
    ec.check_parameters_default_constructible,
    ec.check_get_params_invariance,
    ec.check_set_params,
])
def test_sklearn_parameter_checks(check):
    check("ActionSpotter", ActionSpotter())


def test_fit_predict_equals_train_extract():
    recs = recordings()
    est = ActionSpotter(task=TASK, phmm_states=int(PHMM_STATES)).fit(recs)
    models = asp.train(recordings=recs, task=TASK, phmm_states=int(PHMM_STATES))
    assert [m.to_json() for m in est.models_] == [m.to_json() for m in models]
    rec = recs[-1][1]
    assert est.predict(rec) == asp.extract(models, rec)
    assert est.predict([rec, recs[0][1]]) == [asp.extract(models, rec),
                                               asp.extract(models, recs[0][1])]
    total = asp.truth(models, rec)["total"]
    assert est.score([rec]) == pytest.approx(total["f1"]) and total["hits"] > 0


def test_clone_get_set_params_and_not_fitted():
    est = ActionSpotter(method="all", phmm_states=7)
    c = clone(est)
    assert c.get_params() == est.get_params() and c is not est
    assert c.set_params(k=12).k == 12 and est.k == 30
    from sklearn.exceptions import NotFittedError

    with pytest.raises(NotFittedError):
        c.predict(recordings()[0][1])
    with pytest.raises(TypeError, match=r"X item 0: expected an actionspot.Recording"):
        ActionSpotter().fit([5])


def test_grid_search_and_pipeline_clone_it():
    recs = recordings()
    grid = GridSearchCV(ActionSpotter(task=TASK), {"phmm_states": [4, 6]}, cv=2)
    grid.fit(recs)
    assert grid.best_params_["phmm_states"] in (4, 6)
    assert len(grid.cv_results_["mean_test_score"]) == 2
    assert all(0.0 <= s <= 1.0 for s in grid.cv_results_["mean_test_score"])
    pipe = Pipeline([("spot", ActionSpotter(task=TASK, phmm_states=4))]).fit(recs)
    assert pipe.predict([recs[0][1]]) == [pipe.named_steps["spot"].predict(recs[0][1])]
