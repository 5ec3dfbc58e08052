"""Shared fixtures: the thesis' plant and contact; Hypothesis profiles.

Property tests run derandomized by default, so a run is reproducible and a
failure is the same on every machine.  ``HYPOTHESIS_PROFILE=explore`` draws new
examples on every run (and more of them), to look for counterexamples.
"""

from __future__ import annotations

import os

import pytest
from hypothesis import settings

settings.register_profile("deterministic", derandomize=True, database=None)
settings.register_profile("explore", derandomize=False, max_examples=200)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "deterministic"))

from forcekit.models import ContactSpring, irb2000_joint1


@pytest.fixture(scope="session")
def preset():
    """IRB2000 joint 1, thesis eq. (4.7)."""
    return irb2000_joint1()


@pytest.fixture(scope="session")
def screen():
    """The thesis' screen (k = 5 N/rad, eq. (5.1)), with a test lever of 0.014 Nm/N: larger
    than the scenarios' 0.006 so the coupling of the force into the arm shows clearly."""
    return ContactSpring(k=5.0, lever_arm=0.014)
