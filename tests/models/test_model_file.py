"""Model files (TOML): round trips in both forms, presets, and bad files naming the key."""

from __future__ import annotations

import tomllib

import numpy as np
import pytest
import tomli_w

import warnings

from scipy import signal

from forcekit import ForcekitError, ModelConversionWarning, ParameterError, ScenarioError
from forcekit.models import TwoMassFit, TwoMassJoint, fit_two_mass, irb2000_joint1, load_model, save_model
from forcekit.models._model_file import MAX_THETA, PHYSICAL_KEYS, TRANSFER_KEYS

# A physically consistent joint of roughly the preset's size (J1 = 1/700 kg m^2).
PHYS = dict(J1=1 / 700, J2=0.0019, k=16.4, d=0.003, D1=0.008, D2=0.014)


def write(path, data: dict):
    path.write_text(tomli_w.dumps(data))
    return path


def test_preset_round_trips_exactly(tmp_path):
    model = irb2000_joint1()
    path = save_model(model, tmp_path / "sub" / "joint.toml")
    assert path.exists() and not [p for p in path.parent.iterdir() if p.name != "joint.toml"]
    back = load_model(path)
    assert back == model and back.theta == (-11476.0, -2.0, -6.0, 700.0, -7.0, 2.0, 8445.0)
    data = tomllib.loads(path.read_text())["model"]
    assert data["form"] == "theta" and data["name"] == model.name
    # (4.7) is not physically consistent: th6/th2 = -1, th7/th1 = -0.736
    assert data["physical"]["reproduces_theta"] is False
    assert set(data["physical"]) == {*PHYSICAL_KEYS, "reproduces_theta"}
    assert set(data["transfer"]) == set(TRANSFER_KEYS)
    # Bode plot of (4.7): wz ~ 92 rad/s, wp ~ 141 rad/s (thesis sec. 4)
    assert data["transfer"]["wz"] == pytest.approx(92, abs=0.5)
    assert data["transfer"]["wp"] == pytest.approx(141, abs=0.5)


def test_theta_round_trip_keeps_every_digit(tmp_path):
    theta = (-11476.123456789012, -2.5e-3, -6.0000000001, 700.1, -7.0, 2.0e-7, 8445.987654321)
    model = TwoMassJoint.from_theta(theta, name="fitted")
    back = load_model(save_model(model, tmp_path / "m.toml", source="a fit"))
    assert back.theta == model.theta and back.name == "fitted"
    assert tomllib.loads((tmp_path / "m.toml").read_text())["model"]["source"] == "a fit"


def test_physical_form_loads_and_matches_from_physical(tmp_path):
    path = write(tmp_path / "p.toml", {"model": {"name": "phys", "form": "physical", "physical": PHYS}})
    model = load_model(path)
    assert model == TwoMassJoint.from_physical(**PHYS, name="phys")
    assert model.is_consistent()


def test_physical_table_written_by_save_model_reloads_the_same_model(tmp_path):
    model = TwoMassJoint.from_physical(**PHYS, name="consistent")
    data = tomllib.loads(save_model(model, tmp_path / "m.toml").read_text())
    assert data["model"]["physical"]["reproduces_theta"] is True
    # the informational table is a complete physical model file of its own
    data["model"]["form"] = "physical"
    del data["model"]["theta"]
    back = load_model(write(tmp_path / "p.toml", data))
    np.testing.assert_allclose(back.theta, model.theta, rtol=1e-12)


def test_preset_file(tmp_path):
    assert load_model(write(tmp_path / "a.toml", {"model": {"preset": "irb2000_joint1"}})) == irb2000_joint1()
    named = load_model(write(tmp_path / "b.toml", {"model": {"preset": "irb2000_joint1", "name": "j1"}}))
    assert named.theta == irb2000_joint1().theta and named.name == "j1"


def test_save_model_rejects_other_objects(tmp_path):
    with pytest.raises(ParameterError, match="TwoMassJoint"):
        save_model("not a model", tmp_path / "x.toml")
    assert not (tmp_path / "x.toml").exists()


THETA = [-11476.0, -2.0, -6.0, 700.0, -7.0, 2.0, 8445.0]


@pytest.mark.parametrize(
    "data, error, key",
    [
        ({"model": {"form": "theta", "theta": THETA}, "extra": {}}, ScenarioError, "extra"),
        ({"other": 1}, ScenarioError, "other"),
        ({"model": {"form": "theta", "theta": THETA, "J1": 1.0}}, ScenarioError, "model.J1"),
        ({"model": {"name": "no table"}}, ScenarioError, "model.form"),
        ({"model": {"theta": THETA, "physical": PHYS}}, ScenarioError, "model.form"),
        ({"model": {"form": "matrix", "theta": THETA}}, ScenarioError, "model.form"),
        ({"model": {"form": "theta"}}, ScenarioError, "model.theta"),
        ({"model": {"form": "theta", "theta": THETA[:6]}}, ScenarioError, "model.theta"),
        ({"model": {"form": "theta", "theta": [*THETA[:2], "x", *THETA[3:]]}}, ScenarioError,
         "model.theta[2]"),
        ({"model": {"form": "theta", "theta": [*THETA[:3], -700.0, *THETA[4:]]}}, ParameterError,
         "model.theta[3]"),
        ({"model": {"form": "theta", "theta": THETA, "name": 3}}, ScenarioError, "model.name"),
        ({"model": {"form": "theta", "theta": THETA, "physical": 1.0}}, ScenarioError, "model.physical"),
        ({"model": {"form": "physical"}}, ScenarioError, "model.physical"),
        ({"model": {"form": "physical", "physical": {k: v for k, v in PHYS.items() if k != "J2"}}},
         ScenarioError, "model.physical.J2"),
        ({"model": {"form": "physical", "physical": {**PHYS, "k": -1.0}}}, ParameterError,
         "model.physical.k"),
        ({"model": {"form": "physical", "physical": {**PHYS, "mass": 1.0}}}, ScenarioError,
         "model.physical.mass"),
        ({"model": {"form": "physical", "physical": {**PHYS, "d": True}}}, ScenarioError,
         "model.physical.d"),
        ({"model": {"form": "physical", "physical": PHYS, "theta": THETA}}, ScenarioError, "model.theta"),
        ({"model": {"preset": "irb6600"}}, ScenarioError, "model.preset"),
        ({"model": {"preset": "irb2000_joint1", "theta": THETA}}, ScenarioError, "model.theta"),
        ({"model": 3}, ScenarioError, "model"),
        ({}, ScenarioError, "model"),
    ],
)
def test_bad_files_name_the_key(tmp_path, data, error, key):
    path = write(tmp_path / "bad.toml", data)
    with pytest.raises(error) as info:
        load_model(path)
    assert isinstance(info.value, ForcekitError)
    assert key in str(info.value) and str(path) in str(info.value)


def test_unreadable_files(tmp_path):
    with pytest.raises(ScenarioError, match="no such model file"):
        load_model(tmp_path / "missing.toml")
    (tmp_path / "broken.toml").write_text("[model\nform = ")
    with pytest.raises(ScenarioError, match="malformed TOML"):
        load_model(tmp_path / "broken.toml")
    (tmp_path / "binary.toml").write_bytes(b"\xff\xfe\x00")
    with pytest.raises(ScenarioError, match="cannot read"):
        load_model(tmp_path / "binary.toml")


# --- the form from the table present -------------------------------------------------

def test_form_is_inferred_from_the_table_present(tmp_path):
    phys = load_model(write(tmp_path / "p.toml", {"model": {"physical": PHYS}}))
    assert phys == TwoMassJoint.from_physical(**PHYS)
    theta = load_model(write(tmp_path / "t.toml", {"model": {"theta": THETA}}))
    assert theta.theta == tuple(THETA)


def test_both_tables_without_form_is_ambiguous(tmp_path):
    path = write(tmp_path / "b.toml", {"model": {"theta": THETA, "physical": PHYS}})
    with pytest.raises(ScenarioError, match=r"both model.theta and \[model.physical\].*form"):
        load_model(path)


# --- magnitudes that break the linear algebra downstream --------------------------------

def test_huge_stiffness_names_the_field_and_the_limit(tmp_path):
    path = write(tmp_path / "k.toml", {"model": {"physical": {**PHYS, "k": 1e300}}})
    with pytest.raises(ParameterError) as info:
        load_model(path)
    message = str(info.value)
    assert "model.physical.k = 1e+300" in message and "k/J1" in message
    assert f"{MAX_THETA:g}" in message and str(path) in message


def test_tiny_inertia_and_huge_theta_are_refused(tmp_path):
    with pytest.raises(ParameterError, match=r"model.physical.J1 = 1e-300: k/J1 = 1.64e\+301"):
        load_model(write(tmp_path / "j.toml", {"model": {"physical": {**PHYS, "J1": 1e-300}}}))
    with pytest.raises(ParameterError, match=r"model.theta\[0\] \(th1\) = -10000000000000.0: expected \|th1\| <= 1e\+12"):
        load_model(write(tmp_path / "t.toml", {"model": {"theta": [-1e13, *THETA[1:]]}}))
    # the limit itself is accepted
    load_model(write(tmp_path / "ok.toml", {"model": {"theta": [-MAX_THETA, *THETA[1:]]}}))


# --- polynomial (ARX/ARMAX) files: fitted by a two-mass joint, or refused ------------------

def zoh_polynomials(model: TwoMassJoint, Ts: float):
    """The exact ZOH sampling of ``model`` as B(q)/A(q) in powers of q^-1."""
    sysd = signal.cont2discrete((model.A, model.B.reshape(4, 1), model.C.reshape(1, 4),
                                 np.zeros((1, 1))), Ts, method="zoh")
    num, den = signal.ss2tf(*sysd[:4])
    return den, num[0]


def polynomial_file(path, A, B, Ts, structure="arx"):
    nb = len(B) - 1
    return write(path, {"model": {"structure": structure, "Ts": Ts, "A": list(map(float, A)),
                                  "B": list(map(float, B)), "C": [1.0],
                                  "orders": {"na": len(A) - 1, "nb": nb, "nc": 0, "nk": 1},
                                  "source": "test"}})


@pytest.mark.parametrize("Ts", [0.005, 0.01])
def test_fit_recovers_a_consistent_joint_from_its_sampled_polynomials(Ts):
    true = TwoMassJoint.from_physical(**PHYS)
    fit = fit_two_mass(*zoh_polynomials(true, Ts), Ts)
    assert isinstance(fit, TwoMassFit) and fit.Ts == Ts
    assert fit.residual < 1e-8 and fit.max_error < 1e-7
    # the transfer function determines a consistent theta uniquely, (4.6)
    np.testing.assert_allclose(fit.model.theta, true.theta, rtol=1e-6)
    assert fit.band[1] == pytest.approx(0.9 * np.pi / Ts)


def test_fit_of_the_inconsistent_preset_keeps_its_transfer_function():
    preset = irb2000_joint1()
    fit = fit_two_mass(*zoh_polynomials(preset, 0.005), 0.005)
    assert fit.residual < 1e-8
    got, want = fit.model.transfer_parameters(), preset.transfer_parameters()
    for key in TRANSFER_KEYS:
        assert getattr(got, key) == pytest.approx(getattr(want, key), rel=1e-6)
    assert fit.model.is_consistent()      # one physical model with (4.7)'s frequency response


def test_polynomial_file_loads_with_a_warning_stating_the_residual(tmp_path):
    true = TwoMassJoint.from_physical(**PHYS)
    path = polynomial_file(tmp_path / "arx.toml", *zoh_polynomials(true, 0.005), 0.005)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        model = load_model(path)
    [w] = [w for w in caught if issubclass(w.category, ModelConversionWarning)]
    assert "residual" in str(w.message) and str(path) in str(w.message)
    assert isinstance(w.message.fit, TwoMassFit) and w.message.fit.model.theta == model.theta
    np.testing.assert_allclose(model.theta, true.theta, rtol=1e-6)
    assert "two-mass fit of the arx model" in model.name


def test_polynomial_file_that_is_no_joint_is_refused_with_the_way_forward(tmp_path):
    # a first-order lag: no integrator, no resonance
    path = polynomial_file(tmp_path / "lag.toml", [1.0, -0.9], [0.0, 0.1], 0.01, "armax")
    with pytest.raises(ParameterError) as info:
        load_model(path)
    message = str(info.value)
    assert "armax model" in message and "residual" in message
    assert "forcekit identify DATA --structure two-mass" in message


def test_max_residual_is_the_callers_choice(tmp_path):
    true = TwoMassJoint.from_physical(**PHYS)
    A, B = zoh_polynomials(true, 0.005)
    path = polynomial_file(tmp_path / "arx.toml", A, B * (1 + 0.05 * np.arange(B.size)), 0.005)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ModelConversionWarning)
        load_model(path, max_residual=0.5)
    with pytest.raises(ParameterError, match="more than 1e-06 % allowed"):
        load_model(path, max_residual=1e-8)


@pytest.mark.parametrize("table, key", [
    ({"structure": "arx", "Ts": 0.0, "A": [1.0, -0.5], "B": [0.0, 1.0]}, "model.Ts"),
    ({"structure": "arx", "Ts": 0.01, "A": [2.0, -0.5], "B": [0.0, 1.0]}, "model.A"),
    ({"structure": "arx", "Ts": 0.01, "A": [1.0, -0.5], "B": "x"}, "model.B"),
    ({"structure": "arx", "Ts": 0.01, "A": [1.0, -0.5], "B": [0.0, 1.0], "theta": THETA}, "model.theta"),
    ({"structure": "state-space"}, "model.structure"),
    ({"structure": "arx", "Ts": 0.01, "A": [1.0, -0.5], "B": [0.0, 1.0], "name": 3}, "model.name"),
])
def test_bad_polynomial_files_name_the_key(tmp_path, table, key):
    path = write(tmp_path / "bad.toml", {"model": table})
    with pytest.raises(ForcekitError) as info:
        load_model(path)
    assert key in str(info.value) and str(path) in str(info.value)


def test_rigid_friction_file_is_refused_with_the_reason(tmp_path):
    path = write(tmp_path / "rigid.toml", {"model": {
        "structure": "rigid-friction", "source": "forcekit identify",
        "params": {"M": {"value": 95.0, "std": 0.1}, "Fv": {"value": 203.0}}}})
    with pytest.raises(ScenarioError) as info:
        load_model(path)
    message = str(info.value)
    assert "no spring" in message and "--structure two-mass" in message and str(path) in message
