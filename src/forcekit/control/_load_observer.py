"""An observer of the joint and of a constant load torque on its arm (integral action).

The observer (6.3) of the thesis models the joint (4.7) only.  A contact force
that also loads the arm (through the contact's lever arm), or any other constant
torque on it, is then a model error: the estimate is biased at rest and the
impedance law (6.8) settles away from its designed equilibrium (sec. 6.3: "no
integral action is used").  The classical remedy is to model the disturbance
and estimate it (Johnson 1971; Franklin, Powell & Workman 1998, sec. 8.5;
Astrom & Wittenmark 1997, ch. 4): the joint is augmented with a constant
load torque ``d`` on the arm,

    x' = A x + B u + B_load d,   d' = 0,   y = C x,

i.e. ``z = [x, d]``, ``A_a = [[A, B_load], [0, 0]]``, ``B_a = [B, 0]``,
``C_a = [C, 0]``.  (A_a, C_a) is observable from the motor position whenever
(A, C) is and the load is not invisible at rest (the PBH test at s = 0: a
load torque on the arm deflects the gearbox, which the motor angle shows);
:func:`load_observer` checks it.  The observer then contains an integrator
driven by the innovation, so at rest the innovation is zero and the estimate
equals the plant's state and the load, whatever the constant load is.

The implementation is the one of :mod:`forcekit.control._observer`: the
augmented model sampled exactly with the input held (its ``Phi`` is the sampled
joint plus the load's sampled input column, exact for a constant load), in
current-estimator form, with the continuous design's poles mapped by
``exp(p Ts)``.

References
----------
C. D. Johnson, "Accommodation of external disturbances in linear regulator
and servomechanism problems", IEEE TAC 16(6), 1971.  G. F. Franklin,
J. D. Powell and M. L. Workman, *Digital Control of Dynamic Systems*, 3rd ed.,
Addison-Wesley 1998, sec. 8.2.2 (current estimator) and sec. 8.5 (integral control and disturbance
estimation).  K. J. Astrom and B. Wittenmark, *Computer-Controlled Systems*,
3rd ed., Prentice Hall 1997, ch. 4 (disturbance models, integral action by
an observer).  Henriksson 2000, eq. (6.3), sec. 6.3, Appendix B.4
(``polybutt(4, 110)``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._core import validate as v
from .._core.errors import ParameterError
from ._observer import ObserverDesign, butterworth_poles, place_observer

__all__ = ["LoadObserverDesign", "load_observer", "augmented_joint"]


@dataclass(frozen=True)
class _AugmentedJoint:
    """The joint with a constant arm load torque as a fifth state (what the observer design reads)."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    B_load: np.ndarray


def augmented_joint(model) -> _AugmentedJoint:
    """``A_a = [[A, B_load], [0, 0]]``, ``B_a = [B, 0]``, ``C_a = [C, 0]``, ``B_load_a = [B_load, 0]``.

    Parameters
    ----------
    model : TwoMassJoint
        The plant (four states, ``B_load`` the column of a load torque on the arm).
    """
    A, B, C, Bl = (np.asarray(a, float) for a in (model.A, model.B, model.C, model.B_load))
    if A.shape != (4, 4) or B.shape != (4,) or C.reshape(-1).shape != (4,) or Bl.shape != (4,):
        raise ParameterError(f"model with A of shape {A.shape}: expected the two-mass layout "
                             "(x = [phi1, w1, phi2, w2]) with a load-torque column B_load")
    Aa = np.zeros((5, 5))
    Aa[:4, :4], Aa[:4, 4] = A, Bl
    return _AugmentedJoint(A=v.frozen(Aa), B=v.frozen(np.append(B, 0.0)),
                           C=v.frozen(np.append(C.reshape(-1), 0.0)), B_load=v.frozen(np.append(Bl, 0.0)))


@dataclass(frozen=True, eq=False)
class LoadObserverDesign:
    """An observer of the joint's state and of a constant load torque on the arm.

    Attributes
    ----------
    augmented : ObserverDesign
        The observer of the augmented model, states ``[phi1, w1, phi2, w2, d]``
        (``d`` in Nm, positive decelerating the arm like ``B_load``): its ``Ko``,
        ``poles``, ``Phi``, ``Gu``, ``Gf``, ``Kc`` are five-dimensional.
    load_column : ndarray (4,)
        ``B_load`` of the plant the observer was designed for.
    """

    augmented: ObserverDesign
    load_column: np.ndarray

    @property
    def Ts(self) -> float:
        """Sample period of the implementation (s)."""
        return self.augmented.Ts

    @property
    def Ko(self) -> np.ndarray:
        """Continuous gain (5,) of ``zhat' = A_a zhat + B_a u + Ko (y - C_a zhat)``."""
        return self.augmented.Ko

    @property
    def Kc(self) -> np.ndarray:
        """Current-estimator gain (5,) of the sampled augmented model."""
        return self.augmented.Kc

    @property
    def poles(self) -> np.ndarray:
        """Eigenvalues of A_a - Ko C_a (rad/s)."""
        return self.augmented.poles

    @property
    def lever_arm(self) -> float:
        """The lever arm (m) through which the measured force enters as a known load (0: none)."""
        return self.augmented.lever_arm


def load_observer(model, radius: float = 110.0, Ts: float = 0.005, *, poles=None,
                  lever_arm: float = 0.0) -> LoadObserverDesign:
    """Observer of the joint and a constant arm load torque, poles on a Butterworth pattern.

    Parameters
    ----------
    model : TwoMassJoint
        The plant.
    radius : float
        Radius (rad/s) of the five poles' Butterworth pattern (as Appendix B.4
        places the four of (6.3) with ``polybutt(4, 110)``; the fifth, for the
        load, lands on the real axis at ``-radius``).
    Ts : float
        Sample period of the implementation (s).
    poles : array_like (5,), optional
        The observer poles instead of the pattern (rad/s).
    lever_arm : float
        Feed the measured force in as a known load through this lever arm (m);
        0 (default) leaves the whole contact load to the load state.

    Returns
    -------
    LoadObserverDesign

    Raises
    ------
    ParameterError
        A model that is not the two-mass joint, poles not in the open left
        half-plane, or an augmented model that is not observable.
    """
    aug = augmented_joint(model)
    target = butterworth_poles(5, radius) if poles is None else poles
    design = place_observer(aug, target, Ts, lever_arm=lever_arm,
                            method="butterworth" if poles is None else "poles")
    return LoadObserverDesign(augmented=design, load_column=v.frozen(np.asarray(model.B_load, float)))
