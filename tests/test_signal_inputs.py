"""References, surfaces and forces as arrays with their times or as functions (issue 9, item 5)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from forcekit import ParameterError
from forcekit.control import ImpedanceController
from forcekit.models import ContactSpring
from forcekit.signals import Function, Interpolated, Steps, Table, as_signal, describe
from forcekit.simulation import simulate

LAW = ImpedanceController(K=5, D=1, Kc=0.02, Ti=2.0, torque_limit=0.6)


def test_samples_with_times_are_linear_between_the_samples():
    t = np.array([0.0, 1.0, 3.0])
    sig = as_signal("reference", (t, np.array([0.0, 2.0, 1.0])))
    assert isinstance(sig, Interpolated) and sig.hold == "linear"
    at = np.array([-1.0, 0.5, 2.0, 5.0])
    # the same rule as Table, held at the ends
    np.testing.assert_array_equal(sig.value(at), Table((0.0, 1.0, 3.0), (0.0, 2.0, 1.0)).value(at))
    np.testing.assert_array_equal(sig.derivative(at), [0.0, 2.0, -0.5, 0.0])


def test_zero_order_hold_holds_each_sample_until_the_next():
    sig = Interpolated([0.0, 1.0, 2.0], [3.0, 4.0, 5.0], hold="zoh")
    steps = Steps(3.0, times=(1.0, 2.0), values=(4.0, 5.0))
    at = np.array([0.0, 0.999, 1.0, 1.5, 2.0, 9.0])
    np.testing.assert_array_equal(sig.value(at), steps.value(at))
    assert not np.any(sig.derivative(at))


def test_function_is_called_per_time_and_differentiated():
    calls = []

    def f(t):
        calls.append(t)
        return 2.0 if t >= 1.0 else math.sin(t)     # not vectorisable: one float at a time

    sig = as_signal("reference", f)
    assert isinstance(sig, Function)
    np.testing.assert_array_equal(sig.value(np.array([0.5, 1.5])), [math.sin(0.5), 2.0])
    assert calls == [0.5, 1.5] and all(isinstance(c, float) for c in calls)
    np.testing.assert_allclose(sig.derivative(np.array([0.3])), [math.cos(0.3)], rtol=1e-8)
    exact = Function(math.sin, derivative_function=math.cos)
    assert exact.derivative(np.array([0.3]))[0] == math.cos(0.3)


def test_simulate_takes_arrays_and_functions_like_the_equivalent_signal(preset):
    kw = dict(duration=2.0, contact=ContactSpring(k=5.0), surface=7.0)
    t = np.linspace(0.0, 2.0, 41)
    ramp = 5.0 * t
    ref_table = simulate(preset, LAW, reference=Table(tuple(t), tuple(ramp)), **kw)
    ref_arrays = simulate(preset, LAW, reference=(t, ramp), **kw)
    ref_func = simulate(preset, LAW, reference=lambda s: 5.0 * min(s, 2.0), **kw)
    np.testing.assert_array_equal(ref_arrays.x, ref_table.x)
    np.testing.assert_allclose(ref_func.x, ref_table.x, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(ref_arrays.reference, 5.0 * ref_arrays.t, rtol=1e-12)
    # the surface and the external force take the same forms
    moving = simulate(preset, LAW, duration=2.0, reference=10.0, contact=ContactSpring(k=5.0),
                      surface=(np.array([0.0, 2.0]), np.array([7.0, 6.0])))
    np.testing.assert_allclose(moving.surface, 7.0 - 0.5 * moving.t, rtol=1e-12)
    pushed = simulate(preset, LAW, duration=1.0, contact=ContactSpring(lever_arm=0.01),
                      external_force=lambda s: 10.0)
    assert np.all(pushed.force == 10.0)


def test_runtime_loop_takes_the_same_forms(preset):
    from forcekit.runtime import SimulatedJoint, run_loop

    t = np.array([0.0, 0.5])
    report = run_loop(LAW, SimulatedJoint(preset), duration=0.5, reference=(t, np.array([0.0, 1.0])),
                      clock="simulated")
    assert report.status == "completed"


BIG = np.arange(100_000, dtype=float)


@pytest.mark.parametrize("value, words", [
    (BIG, ["shape (100000,)", "float64", "needs its times"]),
    ((BIG, BIG[:-1]), ["shape (100000,)", "shape (99999,)", "equal length"]),
    ((BIG[::-1].copy(), BIG), ["strictly increasing", "times[1]"]),
    ((BIG, np.where(BIG == 7, np.nan, BIG)), ["values[7] = nan", "1 non-finite"]),
    (list(range(1000)), ["list of 1000 items"]),
])
def test_bad_arrays_are_summarised_never_printed_whole(preset, value, words):
    with pytest.raises(ParameterError) as info:
        simulate(preset, LAW, duration=0.1, reference=value)
    msg = str(info.value)
    assert "reference" in msg and len(msg) < 400, msg
    for w in words:
        assert w in msg, (w, msg)


def test_a_failing_function_names_the_time(preset):
    with pytest.raises(ParameterError, match=r"reference: the function raised ZeroDivisionError .* t = 0 s"):
        simulate(preset, LAW, duration=0.1, reference=lambda t: 1.0 / t)
    with pytest.raises(ParameterError, match=r"returned nan at t = 0 s"):
        simulate(preset, LAW, duration=0.1, reference=lambda t: math.nan)


def test_describe_keeps_small_values_readable():
    assert describe(np.array([1.0, 2.0])) == "[1.0, 2.0]"
    assert describe(np.zeros((3, 4))) == "<array of shape (3, 4), dtype float64>"
    assert describe("ten") == "'ten'"
