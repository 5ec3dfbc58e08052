"""python-control systems as two-mass joints: any realisation of the (4.5) transfer functions.

A :class:`control.StateSpace` or :class:`control.TransferFunction` with named
signals is read channel by channel: inputs ``tau`` (motor torque, Nm) and,
optionally, ``load`` (a load torque on the arm, Nm, positive decelerating it, as
:attr:`TwoMassJoint.B_load`); outputs ``phi1`` (motor angle, rad) and, optionally,
``phi2`` (arm angle, motor rad).  The coordinates do not matter: the seven thetas
are computed from the transfer-function coefficients, so every minimal (or, after
cancelling common factors, non-minimal) realisation of the same transfer functions
gives the same joint.

The torque-to-motor-angle transfer function of (4.5),

    G(s) = th4 (s^2 + (th6 - th5) s + th7) / (s (s^3 + a3 s^2 + a2 s + a1)),

fixes six of the seven thetas (th4, th6 - th5, th7, a3, a2, a1; eq. (4.6)).
The seventh comes from, in this order,

* the load channel: ``load -> phi1 = -(th7 th4 / th1) (th2 s + th1) / den``, whose
  zero gives th2/th1;
* the arm-angle output: ``tau -> phi2 = th4 (th6 s + th7) / den`` gives th6;
* else the consistency relation th6/th2 = th7/th1 (one physical model, as
  :meth:`TwoMassJoint.from_transfer_parameters`), a quadratic in th2/th1.

Every given channel is then compared with the joint's: the largest relative
frequency-response error (the discrepancy) is reported, and a system it does not
represent to ``rtol`` is refused, naming the channel.

References
----------
Henriksson 2000, eqs. (4.4)-(4.6).
"""

from __future__ import annotations

import math
import sys as _sys
from dataclasses import dataclass
from typing import Any

import numpy as np

from .._core.errors import ParameterError
from ._two_mass import TwoMassJoint

__all__ = ["PlantConversion", "two_mass_from_lti", "is_lti", "as_plant"]

_TOL_ZERO_POLE = 1e-8     # |smallest pole| / |largest| below this counts as the integrator
_TRIM = 1e-6              # a numerator term this small (on the poles' frequency scale) is round-off


@dataclass(frozen=True)
class PlantConversion:
    """A python-control system read as a :class:`TwoMassJoint`, with the discrepancy.

    Attributes
    ----------
    joint : TwoMassJoint
        The (4.5) model.
    channels : tuple of str
        The channels compared, e.g. ``('tau -> phi1', 'load -> phi1')``.
    seventh : str
        What fixed the seventh theta (see the module notes).
    discrepancy : float
        Largest relative frequency-response error |G - G_joint| / |G_joint| over
        the channels and a logarithmic grid around the poles and zeros.
    """

    joint: TwoMassJoint
    channels: tuple[str, ...]
    seventh: str
    discrepancy: float

    def summary(self) -> dict[str, Any]:
        """A JSON-friendly record (for a result's ``meta``)."""
        return {"theta": list(self.joint.theta), "channels": list(self.channels),
                "seventh_theta_from": self.seventh, "discrepancy": self.discrepancy}


def is_lti(obj: Any) -> bool:
    """True for a python-control LTI system (without importing python-control)."""
    control = _sys.modules.get("control")
    return control is not None and isinstance(obj, control.LTI)


def as_plant(model: Any) -> tuple[Any, PlantConversion | None]:
    """The plant the simulator runs: a joint as it is, a python-control system converted."""
    if is_lti(model):
        conv = two_mass_from_lti(model)
        return conv.joint, conv
    if all(hasattr(model, name) for name in ("A", "B", "B_load")):
        return model, None
    raise ParameterError(
        f"model = {type(model).__name__}: expected a TwoMassJoint (or an object with A, B and "
        "B_load), or a control.StateSpace / TransferFunction with inputs named 'tau' (and 'load')")


def _fail(why: str, hint: str = "") -> ParameterError:
    return ParameterError(f"sys is not a two-mass joint of Henriksson 2000, eq. (4.5): {why}{hint}")


def _index(labels: list[str], wanted: dict[str, str | None], kind: str) -> dict[str, int]:
    """Map roles ('torque', 'load', ...) to signal indices by name."""
    names = {name: role for role, name in wanted.items() if name is not None}
    if len(labels) == 1 and labels[0] not in names:
        return {next(iter(wanted)): 0}       # one unnamed signal: the main one
    found = {}
    for i, label in enumerate(labels):
        if label not in names:
            raise _fail(f"{kind} {label!r} is not one of {sorted(names)}")
        found[names[label]] = i
    return found


def _channel_tf(system, out: int, inp: int):
    """Monic numerator and denominator of one channel, common factors cancelled.

    For a state-space channel the denominator comes from the eigenvalues of A and
    the numerator from the Markov parameters ``h_k = C A^(k-1) B`` (similarity
    invariants: ``b(s) = a(s) sum_k h_k s^-k``), in balanced coordinates: the
    coefficients of ``ss2tf`` (a difference of two characteristic polynomials)
    lose digits when the numerator is small beside the poles' scale.
    """
    import control

    sub = system[out, inp]
    if isinstance(sub, control.StateSpace):
        A, B, C, D = (np.asarray(m, float) for m in (sub.A, sub.B, sub.C, sub.D))
        n = A.shape[0]
        if n:
            from scipy.linalg import matrix_balance

            _, (scale, _) = matrix_balance(A, separate=True, permute=False)
            A, B, C = A / scale[:, None] * scale[None, :], B / scale[:, None], C * scale[None, :]
        a = np.real(np.poly(np.linalg.eigvals(A))) if n else np.ones(1)
        h, v = [], B[:, 0]
        for _ in range(n):
            h.append(float(C[0] @ v))
            v = A @ v
        b = [sum(a[i] * h[k - 1 - i] for i in range(k)) for k in range(1, n + 1)]
        tf = control.tf(D[0, 0] * a + np.concatenate([[0.0], b]), a)
    else:
        tf = sub
    tf = control.minreal(tf, verbose=False)
    num = np.atleast_1d(np.asarray(tf.num[0][0], dtype=float))
    den = np.atleast_1d(np.asarray(tf.den[0][0], dtype=float))
    num, den = num / den[0], den / den[0]
    # leading numerator coefficients that are round-off: compared on the frequency
    # scale w0 of the poles (b_k w0^k), so that coefficients of different powers compare
    w0 = max(float(np.max(np.abs(np.roots(den)))) if den.size > 1 else 1.0, 1e-300)
    weighted = np.abs(num) * w0 ** np.arange(num.size - 1, -1, -1)
    if not np.any(weighted):
        return np.zeros(1), den
    keep = np.flatnonzero(weighted > _TRIM * weighted.max())[0]
    return num[keep:], den


def _seventh_from_consistency(t4, c, t7, a3, a2, a1):
    """th1, th2, th3, th5 with th6/th2 = th7/th1: a quadratic in r = th2/th1."""
    K = a1 + (c - a3) * t7
    M = a2 - t7 + (c - a3) * c
    roots = np.roots([-K * t7, 2 * M * t7, K - M * c]) if K != 0 else np.array([(M * c - K) / (2 * M * t7)])
    best = None
    for r in (float(x.real) for x in np.atleast_1d(roots) if abs(x.imag) <= 1e-9 * max(1.0, abs(x))):
        den = r * c - 1 - r * r * t7
        if den == 0:
            continue
        t1 = (M - r * K) / den
        if not t1 < 0:
            continue
        t2 = r * t1
        cand = (t1, t2, c - a3 - t2, r * t7 - c)
        nonphysical = cand[1] > 0 or cand[2] > 0 or cand[3] > 0
        if best is None or (best[0] and not nonphysical):
            best = (nonphysical, cand)
    if best is None:
        raise _fail("no th2/th1 satisfies the consistency relation th6/th2 = th7/th1 with th1 < 0 "
                    "(give the load input or the arm-angle output to fix the seventh theta)")
    return best[1]


def _joint_channel(joint: TwoMassJoint, out: str, inp: str):
    import control

    b = joint.B if inp == "torque" else joint.B_load
    c = np.eye(4)[0 if out == "motor_angle" else 2]
    return control.ss(joint.A, np.reshape(b, (4, 1)), c.reshape(1, 4), [[0.0]])


def _frequencies(poles_zeros: np.ndarray) -> np.ndarray:
    """A logarithmic grid two decades beyond the poles and zeros (the integrator left out)."""
    mags = np.abs(poles_zeros)
    mags = mags[mags > _TOL_ZERO_POLE * mags.max(initial=0.0)]   # not the integrator
    lo, hi = (mags.min(), mags.max()) if mags.size else (1.0, 1.0)
    return np.logspace(math.log10(lo) - 2, math.log10(hi) + 2, 400)


def _exact_or_hint(system, name: str) -> tuple[TwoMassJoint | None, str]:
    """A 4-state SISO realisation read exactly when it is in the (4.5) coordinates, else
    (None, where it leaves them) for the error messages; (None, "") for other systems."""
    import control

    if not isinstance(system, control.StateSpace) or system.nstates != 4 or system.ninputs != 1 \
            or system.noutputs != 1:
        return None, ""
    try:
        return TwoMassJoint._from_exact_realisation(system, name=name), ""
    except ParameterError as exc:
        return None, f" (nor is it in the coordinates of (4.5): {exc})"


def two_mass_from_lti(system, *, torque: str = "tau", load: str | None = "load",
                      motor_angle: str = "phi1", arm_angle: str | None = "phi2",
                      rtol: float = 1e-4, name: str = "") -> PlantConversion:
    """Read a python-control system as a two-mass joint, reporting the discrepancy.

    Parameters
    ----------
    system : control.StateSpace or control.TransferFunction
        Continuous time; inputs named ``torque`` (and ``load``), outputs named
        ``motor_angle`` (and ``arm_angle``).  A single input or output may keep a
        default name: it is the torque, or the motor angle.
    torque, load, motor_angle, arm_angle : str
        The signal names to look for.
    rtol : float
        Largest relative frequency-response error accepted.  The error is taken
        point by point, so it peaks at a lightly damped anti-resonance, where
        ``|G|`` is small: there a relative error of 1e-9 in the thetas (the
        round-off of reading a scrambled realisation) shows as about 1e-5.
    name : str
        The joint's label.

    Returns
    -------
    PlantConversion

    Raises
    ------
    ParameterError
        Naming why the system is not of the (4.5) structure: the type, discrete
        time, the inputs or outputs, the order or relative degree of
        ``tau -> phi1``, a missing integrator, or the channel that differs.

    References
    ----------
    Henriksson 2000, eqs. (4.4)-(4.6).
    """
    import control

    if not isinstance(system, (control.StateSpace, control.TransferFunction)):
        raise ParameterError(f"sys = {type(system).__name__}: expected a control.StateSpace or "
                             "control.TransferFunction")
    if system.dt not in (0, None):
        raise _fail(f"dt = {system.dt!r}: expected a continuous-time system (dt = 0)")
    if system.ninputs > 2 or system.noutputs > 2:
        raise _fail(f"{system.ninputs} inputs and {system.noutputs} outputs: expected the inputs "
                    f"{torque!r} (and {load!r}) and the outputs {motor_angle!r} (and {arm_angle!r})")
    ins = _index(list(system.input_labels), {"torque": torque, "load": load}, "input")
    outs = _index(list(system.output_labels), {"motor_angle": motor_angle, "arm_angle": arm_angle},
                  "output")
    if "torque" not in ins:
        raise _fail(f"no input {torque!r}: expected the motor torque among the inputs")
    if "motor_angle" not in outs:
        raise _fail(f"no output {motor_angle!r}: expected the motor angle among the outputs")
    joint, hint = _exact_or_hint(system, name)
    if joint is not None:                # already in the (4.5) coordinates: read exactly
        return PlantConversion(joint, (f"{torque} -> {motor_angle}",), "the (4.5) realisation itself", 0.0)

    num, den = _channel_tf(system, outs["motor_angle"], ins["torque"])
    order, rel = den.size - 1, den.size - num.size
    if order != 4:
        raise _fail(f"{torque} -> {motor_angle} has {order} poles after cancelling common factors: "
                    "expected a minimal order of 4 states (motor and arm, eq. (4.5))", hint)
    if rel != 2 or not np.any(num):
        raise _fail(f"{torque} -> {motor_angle} has relative degree {rel}: expected 2 (the torque "
                    "reaches the motor angle through two integrations)", hint)
    poles = np.roots(den)
    if not np.min(np.abs(poles)) <= _TOL_ZERO_POLE * np.max(np.abs(poles)):
        raise _fail(f"{torque} -> {motor_angle} has no pole at s = 0 (smallest |pole| = "
                    f"{np.min(np.abs(poles)):.6g} rad/s): expected the free joint's integrator", hint)
    t4 = num[0]
    c, t7 = num[1] / t4, num[2] / t4
    a3, a2, a1 = den[1], den[2], den[3]
    if "load" in ins:
        lnum, _ = _channel_tf(system, outs["motor_angle"], ins["load"])
        if lnum.size > 2 or not lnum.any() or lnum[-1] == 0:
            raise _fail(f"{load} -> {motor_angle} has numerator {lnum.tolist()}: expected "
                        "-(th7 th4 / th1) (th2 s + th1), a load torque on the arm", hint)
        r = lnum[0] / lnum[1] if lnum.size == 2 else 0.0           # th2 / th1
        K = a1 + (c - a3) * t7
        M = a2 - t7 + (c - a3) * c
        t1 = (M - r * K) / (r * c - 1 - r * r * t7)
        t2, t3 = r * t1, c - a3 - r * t1
        t5 = (a1 + t3 * t7) / t1
        seventh = f"the {load} input (th2/th1 from the zero of {load} -> {motor_angle})"
    elif "arm_angle" in outs:
        anum, _ = _channel_tf(system, outs["arm_angle"], ins["torque"])
        if anum.size != 2:
            raise _fail(f"{torque} -> {arm_angle} has numerator {anum.tolist()}: expected "
                        "th4 (th6 s + th7)", hint)
        t6 = anum[0] / t4
        t5 = t6 - c
        t1, t2, t3 = np.linalg.solve([[0.0, 1.0, 1.0], [t5, 0.0, -t7], [-1.0, t5, -c]],
                                     [c - a3, a1, a2 - t7])
        seventh = f"the {arm_angle} output (th6 from {torque} -> {arm_angle})"
    else:
        t1, t2, t3, t5 = _seventh_from_consistency(t4, c, t7, a3, a2, a1)
        seventh = "the consistency relation th6/th2 = th7/th1 (one physical model)"
    try:
        joint = TwoMassJoint((t1, t2, t3, t4, t5, c + t5, t7), name=name)
    except ParameterError as exc:
        raise _fail(f"the thetas it implies are not a joint's ({exc})", hint) from None

    worst, channels = 0.0, []
    w = _frequencies(np.concatenate([poles, np.roots(num)]))
    s = 1j * w
    response = system(s, squeeze=False)
    for out_role, i in outs.items():
        for in_role, j in ins.items():
            label = (f"{torque if in_role == 'torque' else load} -> "
                     f"{motor_angle if out_role == 'motor_angle' else arm_angle}")
            channels.append(label)
            ref = _joint_channel(joint, out_role, in_role)(s, squeeze=False)[0, 0]
            err = float(np.max(np.abs(response[i, j] - ref) / np.abs(ref)))
            if not err <= rtol:
                raise _fail(f"channel {label} differs from the (4.5) model fitted to the others by "
                            f"{err:.3g} (largest relative frequency-response error; rtol {rtol:g})",
                            hint)
            worst = max(worst, err)
    return PlantConversion(joint, tuple(channels), seventh, worst)
