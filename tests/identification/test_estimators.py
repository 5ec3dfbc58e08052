"""Every estimator in forcekit.identification keeps scikit-learn's estimator contract.

The classes are discovered from the package's exports, so a new estimator is
checked as soon as it is exported (and must get an example below).  The contract:
Buitinck et al. 2013 and scikit-learn's "Developing scikit-learn estimators"
(settings stored as given, get_params/set_params, clone, a fitted check).
"""

from __future__ import annotations

import copy
import inspect
import math

import numpy as np
import pytest
from scipy import signal

from forcekit import ForcekitError, ParameterError
from forcekit import identification
from forcekit.identification import (ARMAX, ARX, ConstantVelocityFriction, Estimator, IODataset,
                                     NotFittedError, ResolverRippleEstimator, RigidJointIDIM,
                                     RigidJointModel, ToolLoadEstimator, TorqueRampFriction,
                                     TwoMassPEM,
                                     fit_percent_value, open_loop_response, save_polynomial_model,
                                     thesis_prbs)
from forcekit.identification._arx import polynomial_model_to_mapping
from forcekit.models import TwoMassJoint, irb2000_joint1


def _exported_classes() -> list[type]:
    return [obj for name in identification.__all__
            if isinstance(obj := getattr(identification, name), type)]


ESTIMATORS = [c for c in _exported_classes()
              if issubclass(c, Estimator) and not inspect.isabstract(c)]


# --- one small example per estimator: data, constructor arguments, its own fit measure ---

def _polynomial_data() -> IODataset:
    rng = np.random.default_rng(3)
    u = rng.standard_normal(600)
    a = [1.0, -1.2, 0.5]
    y = signal.lfilter([0.0, 0.5, 0.2], a, u) + signal.lfilter([1.0, 0.3], a,
                                                              0.05 * rng.standard_normal(600))
    return IODataset(u=u, y=y, Ts=0.01)


def _two_mass_data() -> tuple[IODataset, TwoMassJoint]:
    plant = TwoMassJoint.from_transfer_parameters(irb2000_joint1().transfer_parameters())
    return open_loop_response(plant, thesis_prbs(seed=1), noise_std=5e-4, seed=2), plant


def _rigid_joint_data() -> IODataset:
    Ts, t = 1e-3, np.arange(6000) * 1e-3
    v = 0.12 * np.sign(np.sin(2 * np.pi * t / 3.0)) * (np.abs(np.sin(2 * np.pi * t / 3.0)) > 0.2)
    q = np.cumsum(np.convolve(v, np.ones(150) / 150, mode="same")) * Ts
    qd = np.gradient(q, Ts)
    force = RigidJointModel.symmetric(95.0, 200.0, 20.0, -3.0).force(qd, np.gradient(qd, Ts))
    return IODataset(u=force + 0.5 * np.random.default_rng(4).standard_normal(q.size), y=q, Ts=Ts)


def _resolver_data() -> np.ndarray:
    from forcekit.models import PositionSensor

    q = 0.3 + 20.0 * np.arange(400) * 5e-3
    return PositionSensor(ripple=((2, 3e-3, 0.5),)).measure(q, 1e-4 * np.random.default_rng(5).standard_normal(400))


def _resolver_measure(m, qm) -> float:
    # the documented measure: the trend refined with the fitted ripple, then its fit (%)
    T = np.vander(np.linspace(-1.0, 1.0, qm.size), m.trend_degree + 1, increasing=True)
    q = T @ np.linalg.lstsq(T, qm, rcond=None)[0]
    for _ in range(m.iterations):
        q = T @ np.linalg.lstsq(T, qm - m.ripple_(q), rcond=None)[0]
    return fit_percent_value(qm - q, m.ripple_(q))


def _ramp_data() -> IODataset:
    from forcekit.studies._chapter7 import _dataset, torque_ramp_run

    return _dataset(torque_ramp_run())


def _ramp_measure(m, d) -> float:
    from scipy.signal import savgol_filter

    q, u, L = d.y[:, 0], d.u[:, 0], m.levels_
    v = savgol_filter(q, m.smoothing, 3, deriv=1, delta=d.Ts)
    a = savgol_filter(q, m.smoothing, 3, deriv=2, delta=d.Ts)
    sl = m.moving_
    return fit_percent_value(u[sl], L.direction * L.coulomb + L.viscous * v[sl] + L.inertia * a[sl])


def _constant_velocity_runs() -> list[IODataset]:
    rng = np.random.default_rng(6)
    t = np.arange(600) * 5e-3
    return [IODataset(u=0.1 * np.sign(w) + 0.02 * w + 0.01 * rng.standard_normal(t.size),
                      y=w * t + 1e-4 * rng.standard_normal(t.size), Ts=5e-3)
            for w in (5.0, 12.0, 20.0, -5.0, -12.0, -20.0)]


def _tool_load_data() -> tuple[np.ndarray, np.ndarray]:
    from scipy.spatial.transform import Rotation

    from forcekit.control import tool_gravity_wrench

    rng = np.random.default_rng(8)
    R = Rotation.random(8, random_state=9).as_matrix()
    W = np.array([np.r_[0.5, -0.2, 1.0, 0.02, 0.0, -0.01] - tool_gravity_wrench(0.3, (0, 0.05, 0), r)
                  for r in R])
    return R, W + 0.01 * rng.standard_normal(W.shape)


def _tool_load_measure(m, d) -> float:
    R, W = d
    return 100.0 * (1.0 - np.linalg.norm(W - m.predict(R)) / np.linalg.norm(W - W.mean(axis=0)))


def _examples() -> dict[type, dict]:
    """class -> data, args, kwargs, another valid setting, an invalid one, its own fit measure."""
    poly = _polynomial_data()
    two_mass, plant = _two_mass_data()
    return {
        ARX: dict(data=poly, args=(2, 2), kwargs={}, other={"nk": 2}, bad={"nb": 0},
                  measure=lambda m, d: m.fit_percent(d, "prediction")),
        ARMAX: dict(data=poly, args=(2, 2, 1), kwargs={"max_iter": 50}, other={"tol": 1e-6},
                    bad={"tol": 2.0}, measure=lambda m, d: m.fit_percent(d, "prediction")),
        TwoMassPEM: dict(data=two_mass, args=(), kwargs={"initial": plant, "max_nfev": 50},
                         other={"estimate_x0": True}, bad={"noise_ratio": 1.0},
                         measure=lambda m, d: m.fit_percent(d)),
        RigidJointIDIM: dict(data=_rigid_joint_data(), args=(), kwargs={"asymmetric": True},
                             other={"cutoff_hz": 80.0}, bad={"decimate": 0},
                             measure=lambda m, d: m.force_fit_percent()),
        ResolverRippleEstimator: dict(data=_resolver_data(), args=(), kwargs={"harmonics": (2,)},
                                      other={"trend_degree": 2}, bad={"iterations": 0},
                                      measure=_resolver_measure),
        TorqueRampFriction: dict(data=_ramp_data(), args=(), kwargs={"threshold": 1e-3},
                                 other={"smoothing": 31}, bad={"smoothing": 4}, measure=_ramp_measure),
        ConstantVelocityFriction: dict(data=_constant_velocity_runs(), args=(), kwargs={"settle": 0.5},
                                       other={"settle": 1.0}, bad={"settle": -1.0},
                                       measure=lambda m, d: fit_percent_value(m.points(d)[1],
                                                                              m.levels_.torque(m.points(d)[0]))),
        ToolLoadEstimator: dict(data=_tool_load_data(), args=(), kwargs={"tolerance": 1e-9},
                                other={"fit_bias": False}, bad={"tolerance": 2.0},
                                measure=_tool_load_measure),
    }


@pytest.fixture(scope="module")
def examples() -> dict[type, dict]:
    return _examples()


@pytest.fixture(scope="module")
def fitted(examples) -> dict[type, Estimator]:
    return {cls: cls(*ex["args"], **ex["kwargs"]).fit(ex["data"]) for cls, ex in examples.items()}


def _new(cls, examples) -> Estimator:
    ex = examples[cls]
    return cls(*ex["args"], **ex["kwargs"])


# --- discovery -------------------------------------------------------------------------

def test_every_exported_fit_class_is_an_estimator_with_an_example(examples):
    with_fit = [c for c in _exported_classes()
                if callable(getattr(c, "fit", None)) and not inspect.isabstract(c)]
    assert {ARX, ARMAX, TwoMassPEM, RigidJointIDIM} <= set(with_fit)
    assert [c.__name__ for c in with_fit if not issubclass(c, Estimator)] == []
    assert set(ESTIMATORS) == set(with_fit)
    # a new estimator needs an example here to be checked
    assert sorted(c.__name__ for c in ESTIMATORS) == sorted(c.__name__ for c in examples)


@pytest.mark.parametrize("cls", ESTIMATORS, ids=lambda c: c.__name__)
def test_one_fitted_check_and_a_score_of_its_own(cls):
    assert cls._check_fitted is Estimator._check_fitted
    assert cls.score is not Estimator.score and cls.fit is not Estimator.fit
    assert "(%)" in (cls.score.__doc__ or "")          # each documents its measure


# --- settings --------------------------------------------------------------------------

@pytest.mark.parametrize("cls", ESTIMATORS, ids=lambda c: c.__name__)
def test_settings_are_the_constructor_parameters_stored_as_given(cls, examples):
    est = _new(cls, examples)
    names = [p for p in inspect.signature(cls.__init__).parameters if p != "self"]
    params = est.get_params(deep=False)
    assert list(params) == names
    for name, value in params.items():
        assert getattr(est, name) is value
    # a copy built from the settings has the same settings (and nothing fitted)
    twin = cls(**params)
    assert twin.get_params(deep=False) == params
    assert not twin.__sklearn_is_fitted__()


@pytest.mark.parametrize("cls", ESTIMATORS, ids=lambda c: c.__name__)
def test_set_params_round_trip_and_change(cls, examples):
    est = _new(cls, examples)
    before = est.get_params()
    assert est.set_params(**before) is est
    assert est.get_params() == before
    other = examples[cls]["other"]
    assert est.set_params(**other) is est
    after = est.get_params()
    assert {k: after[k] for k in other} == other
    assert {k: v for k, v in after.items() if k not in other} == \
        {k: v for k, v in before.items() if k not in other}


@pytest.mark.parametrize("cls", ESTIMATORS, ids=lambda c: c.__name__)
def test_set_params_validates_names_and_values(cls, examples):
    est = _new(cls, examples)
    before = est.get_params()
    with pytest.raises(ParameterError) as info:
        est.set_params(no_such_setting=1)
    message = str(info.value)
    assert isinstance(info.value, ValueError) and isinstance(info.value, ForcekitError)
    assert "no_such_setting" in message
    assert all(name in message for name in before)
    bad = examples[cls]["bad"]
    with pytest.raises(ParameterError, match=f"{cls.__name__}.{next(iter(bad))}"):
        est.set_params(**bad)
    assert est.get_params() == before                 # a refused change changes nothing


@pytest.mark.parametrize("cls", ESTIMATORS, ids=lambda c: c.__name__)
def test_changing_a_setting_discards_the_fit(cls, examples, fitted):
    est = copy.deepcopy(fitted[cls])
    est.set_params(**est.get_params(deep=False))         # the same values: the fit stays
    assert est.__sklearn_is_fitted__()
    est.set_params(**examples[cls]["other"])
    assert not est.__sklearn_is_fitted__()
    assert [n for n in vars(est) if n.endswith("_") and not n.startswith("_")] == []
    with pytest.raises(NotFittedError):
        est.score(examples[cls]["data"])


# --- the fitted check ------------------------------------------------------------------

def _needs_fit(cls) -> list[str]:
    """Public methods and properties that use the fit (the rest read settings or data)."""
    free = {"fit", "get_params", "set_params", "observation", "orders", "param_names",
            "structure", "points"}
    return [n for n in dir(cls) if not n.startswith("_") and n not in free
            and (callable(getattr(cls, n)) or isinstance(getattr(cls, n), property))]


@pytest.mark.parametrize("cls", ESTIMATORS, ids=lambda c: c.__name__)
def test_an_unfitted_estimator_raises_not_fitted_from_every_fitted_only_member(cls, examples):
    est = _new(cls, examples)
    data = examples[cls]["data"]
    members = _needs_fit(cls)
    assert "score" in members
    for name in members:
        attr = inspect.getattr_static(cls, name)
        with pytest.raises(NotFittedError, match=rf"this {cls.__name__} is not fitted yet.*\.fit"):
            if isinstance(attr, property):
                getattr(est, name)
            else:
                required = [p for p in inspect.signature(getattr(est, name)).parameters.values()
                            if p.default is inspect.Parameter.empty
                            and p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD)]
                getattr(est, name)(*[data] * len(required))
    assert issubclass(NotFittedError, ValueError) and issubclass(NotFittedError, AttributeError)


# --- score -------------------------------------------------------------------------------

@pytest.mark.parametrize("cls", ESTIMATORS, ids=lambda c: c.__name__)
def test_score_on_the_fitted_data_is_the_module_fit_measure(cls, examples, fitted):
    est, data = fitted[cls], examples[cls]["data"]
    score = est.score(data)
    assert math.isfinite(score) and 50.0 < score <= 100.0
    assert score == examples[cls]["measure"](est, data)


def test_score_depends_on_the_data(examples, fitted):
    poly = examples[ARX]["data"]
    half = IODataset(u=poly.u[:300], y=poly.y[:300], Ts=poly.Ts)
    assert fitted[ARX].score(half) == fitted[ARX].fit_percent(half, "prediction")
    assert fitted[ARX].score(half) != fitted[ARX].score(poly)


# --- repr --------------------------------------------------------------------------------

def test_repr_shows_the_settings_that_differ_from_their_defaults(examples):
    assert repr(ARX(2, 2)) == "ARX(na=2, nb=2)"
    assert repr(ARX(2, 2, 0)) == "ARX(na=2, nb=2, nk=0)"
    assert repr(ARMAX(4, 2, 2, 1, max_iter=50)) == "ARMAX(na=4, nb=2, nc=2, max_iter=50)"
    assert repr(TwoMassPEM()) == "TwoMassPEM()"
    assert repr(TwoMassPEM(method="innovation", noise_ratio=2.0)) == \
        "TwoMassPEM(method='innovation', noise_ratio=2.0)"
    assert repr(RigidJointIDIM(asymmetric=True)) == "RigidJointIDIM(asymmetric=True)"


# --- scikit-learn --------------------------------------------------------------------------

@pytest.mark.parametrize("cls", ESTIMATORS, ids=lambda c: c.__name__)
def test_sklearn_clone_gives_an_unfitted_estimator_with_equal_settings(cls, examples, fitted):
    base = pytest.importorskip("sklearn.base")
    est = fitted[cls]
    twin = base.clone(est)
    assert type(twin) is cls and twin is not est
    assert twin.get_params() == est.get_params()
    assert not twin.__sklearn_is_fitted__()
    with pytest.raises(NotFittedError):
        twin.score(examples[cls]["data"])
    # the clone fits to the same numbers
    refit = twin.fit(examples[cls]["data"])
    assert refit.score(examples[cls]["data"]) == est.score(examples[cls]["data"])


def test_sklearn_clone_keeps_numpy_settings_and_the_fit_is_unchanged(examples):
    base = pytest.importorskip("sklearn.base")
    data = examples[ARX]["data"]
    est = ARX(np.int64(2), np.int64(2))
    twin = base.clone(est)                           # its identity check: stored as given
    assert twin.get_params() == {"na": 2, "nb": 2, "nk": 1}
    reference = ARX(2, 2).fit(data)
    np.testing.assert_array_equal(twin.fit(data).params_, reference.params_)
    orders = polynomial_model_to_mapping(twin)["model"]["orders"]
    assert all(type(v) is int for v in orders.values())


def test_sklearn_clone_of_the_grey_box_copies_its_mappings(examples):
    base = pytest.importorskip("sklearn.base")
    bounds = {"J1": (0.0, 1.0)}
    est = TwoMassPEM(bounds=bounds)
    assert est.bounds is bounds
    twin = base.clone(est)
    assert twin.bounds == bounds and twin.bounds is not bounds


def test_saved_model_files_are_unchanged_by_numpy_orders(tmp_path, examples):
    data = examples[ARX]["data"]
    a = save_polynomial_model(ARX(np.int64(2), 2).fit(data), tmp_path / "a.toml")
    b = save_polynomial_model(ARX(2, 2).fit(data), tmp_path / "b.toml")
    assert a.read_text() == b.read_text()


# --- the stage's imports -------------------------------------------------------------------

def test_identification_imports_no_other_stage_private_module():
    """Only public names of the stages below (``forcekit._core``'s modules are shared)."""
    import ast
    from pathlib import Path

    def targets(node: ast.AST) -> list[list[str]]:
        """The forcekit modules an import names, as parts below ``forcekit``."""
        if isinstance(node, ast.ImportFrom) and node.level >= 2:        # from ..x._y import
            return [(node.module or "").split(".")]
        if isinstance(node, ast.ImportFrom) and node.level == 0:
            return [(node.module or "").split(".")[1:]] if node.module.startswith("forcekit.") else []
        if isinstance(node, ast.Import):
            return [a.name.split(".")[1:] for a in node.names if a.name.startswith("forcekit.")]
        return []

    package = Path(identification.__file__).parent
    reached = [f"{path.name}:{node.lineno} -> forcekit.{'.'.join(t)}"
               for path in sorted(package.glob("*.py"))
               for node in ast.walk(ast.parse(path.read_text(), str(path)))
               for t in targets(node)
               if t and t[0] not in ("identification", "_core")
               and any(part.startswith("_") for part in t[1:])]
    assert reached == []
