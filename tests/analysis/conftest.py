"""Fixtures of the analysis tests: the thesis' PI example (5.9) as a contact loop, random loops."""

import pytest

from forcekit.analysis import impedance_contact_loop, observer_contact_loop
from forcekit.control import butterworth_observer, lqr_design
from forcekit.models import irb2000_joint1


@pytest.fixture(scope="module")
def model():
    """IRB2000 joint 1, thesis eq. (4.7)."""
    return irb2000_joint1()


@pytest.fixture(scope="module")
def pi_loop(model):
    """The loop of (5.9): Kc = 0.02, Ti = 2, K = 5, D = 1, xc = 7, xr = 10."""
    return impedance_contact_loop(model, controller="pi", Kc=0.02, Ti=2.0, K=5, D=1, xc=7, xr=10)


def _random_contact_loop(rng, model):
    kind = rng.choice(["p", "pi", "observer"])
    if kind == "observer":
        fb = lqr_design(model, K=float(rng.uniform(5, 20)), D=1.0, R=1000.0)
        obs = butterworth_observer(model, float(rng.uniform(60, 150)))
        return observer_contact_loop(model, fb, obs, xc=-3.0, xr=0.0)
    return impedance_contact_loop(model, controller=kind, Kc=float(rng.uniform(0.01, 0.04)),
                                  K=float(rng.uniform(2, 10)), D=float(rng.uniform(0.5, 2)),
                                  xc=7.0, xr=10.0, Ti=float(rng.uniform(1, 4)) if kind == "pi" else None)


@pytest.fixture(scope="session")
def random_contact_loop():
    """``random_contact_loop(rng, model)``: a P, PI or observer law's contact loop with random gains."""
    return _random_contact_loop
