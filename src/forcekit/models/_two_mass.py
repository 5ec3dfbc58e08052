"""Two-mass flexible joint: motor J1 and arm J2 joined by a spring and a damper.

The model is kept in the seven-parameter grey-box form of Henriksson (2000),
eq. (4.5), with state ``x = [phi1, w1, phi2, w2]`` (motor-side angles in rad,
velocities in rad/s), input motor torque ``tau`` (Nm) and output ``phi1``.

References
----------
D. Henriksson, *Observer-based Impedance Control in Robotics*, MSc thesis,
Lund Institute of Technology, 2000, eqs. (4.1)-(4.6).
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from dataclasses import dataclass
from typing import TYPE_CHECKING, ClassVar, Sequence

import numpy as np

from .._core.errors import ModelConsistencyWarning
from .._core.validate import _fail, nonnegative, positive, real

if TYPE_CHECKING:   # python-control loads matplotlib and scipy.signal: imported where used
    import control

__all__ = ["PhysicalParameters", "TransferParameters", "TwoMassJoint"]

# Relative tolerance for the structural zeros/ones of (4.5) in from_statespace.
_STRUCT_RTOL = 1e-9


@dataclass(frozen=True)
class PhysicalParameters:
    """Physical parameters of the two-mass joint, Henriksson 2000, eq. (4.1).

    Inertias J1 (motor), J2 (arm) in kg m^2 and stiffness k in Nm/rad are > 0;
    spring damping d and viscous frictions D1 (motor), D2 (arm) in Nm s/rad are
    >= 0.  Angles are motor-side radians.

    References
    ----------
    Henriksson 2000, eqs. (4.1), (4.3).
    """

    J1: float
    J2: float
    k: float
    d: float
    D1: float
    D2: float

    def __post_init__(self) -> None:
        for f in ("J1", "J2", "k"):
            object.__setattr__(self, f, positive(f"PhysicalParameters.{f}", getattr(self, f)))
        for f in ("d", "D1", "D2"):
            object.__setattr__(self, f, nonnegative(f"PhysicalParameters.{f}", getattr(self, f)))


@dataclass(frozen=True)
class TransferParameters:
    """Parameters of the motor-torque-to-motor-angle transfer function.

    ``G(s) = K (s^2 + 2 zz wz s + wz^2) / (s (s + 1/T) (s^2 + 2 zp wp s + wp^2))``
    with gain K = 1/J1 (rad/(Nm s^2), > 0), real-pole time constant T (s; ``inf``
    for a pole at 0), zero and pole natural frequencies wz, wp (rad/s, > 0) and
    damping ratios zz, zp (-).

    References
    ----------
    Henriksson 2000, eq. (4.4).
    """

    K: float
    T: float
    zz: float
    wz: float
    zp: float
    wp: float

    def __post_init__(self) -> None:
        for f in ("K", "wz", "wp"):
            object.__setattr__(self, f, positive(f"TransferParameters.{f}", getattr(self, f)))
        for f in ("zz", "zp"):
            object.__setattr__(self, f, real(f"TransferParameters.{f}", getattr(self, f)))
        T = real("TransferParameters.T", self.T, allow_inf=True)
        if T == 0:
            raise _fail("TransferParameters.T", T, "a nonzero number (inf for a pole at 0)")
        object.__setattr__(self, "T", T)


@dataclass(frozen=True, repr=False)
class TwoMassJoint:
    """Linear two-mass joint in the grey-box form of Henriksson 2000, eq. (4.5).

    ::

        A = [ 0    1        0    0       ]    B = [0, th4, 0, 0]^T
            [ th1  th2+th3  -th1 -th2    ]    C = [1, 0, 0, 0],  D = 0
            [ 0    0        0    1       ]
            [ th7  th6      -th7 th5-th6 ]

    with th1 = -k/J1, th2 = -d/J1, th3 = -D1/J1, th4 = 1/J1, th5 = -D2/J2,
    th6 = d/J2, th7 = k/J2.  States ``phi1`` (motor angle, rad), ``w1`` (rad/s),
    ``phi2`` (arm angle in motor radians), ``w2`` (rad/s); input ``tau`` (Nm).

    Seven thetas describe six physical parameters: a physically consistent set
    satisfies th6/th2 = th7/th1 (= -J1/J2).  A freely fitted set need not, see
    :attr:`consistency_residual` and :meth:`physical`.

    Parameters
    ----------
    theta : sequence of 7 float
        th1..th7; th1 < 0, th4 > 0, th7 > 0 (positive inertia and stiffness).
    name : str
        Label used in reports.

    References
    ----------
    Henriksson 2000, eqs. (4.3), (4.5).
    """

    theta: tuple[float, ...]
    name: str = ""

    n_states: ClassVar[int] = 4
    state_names: ClassVar[tuple[str, ...]] = ("phi1", "w1", "phi2", "w2")

    def __post_init__(self) -> None:
        try:
            vals = tuple(self.theta)
        except TypeError:
            raise _fail("TwoMassJoint.theta", self.theta, "a sequence of 7 real numbers") from None
        if len(vals) != 7:
            raise _fail("TwoMassJoint.theta", vals, f"7 real numbers th1..th7, got {len(vals)}")
        # "+ 0.0" turns -0.0 (from d = 0) into 0.0 for clean reprs and equality.
        vals = tuple(real(f"TwoMassJoint.th{i + 1}", v) + 0.0 for i, v in enumerate(vals))
        positive("TwoMassJoint.th4", vals[3])
        positive("TwoMassJoint.th7", vals[6])
        if vals[0] >= 0:
            raise _fail("TwoMassJoint.th1", vals[0], "a number < 0 (th1 = -k/J1)")
        if not isinstance(self.name, str):
            raise _fail("TwoMassJoint.name", self.name, "a str")
        object.__setattr__(self, "theta", vals)

    @classmethod
    def from_physical(cls, J1: float, J2: float, k: float, d: float, D1: float, D2: float,
                      *, name: str = "") -> TwoMassJoint:
        """Build from physical parameters (units as in :class:`PhysicalParameters`)
        via the theta mapping of Henriksson 2000, eq. (4.5)."""
        p = PhysicalParameters(J1, J2, k, d, D1, D2)
        theta = (-p.k / p.J1, -p.d / p.J1, -p.D1 / p.J1, 1.0 / p.J1,
                 -p.D2 / p.J2, p.d / p.J2, p.k / p.J2)
        return cls(theta, name=name)

    @classmethod
    def from_theta(cls, theta: Sequence[float], *, name: str = "") -> TwoMassJoint:
        """Build from th1..th7 of Henriksson 2000, eq. (4.5)."""
        return cls(tuple(theta), name=name)

    @classmethod
    def from_statespace(cls, sys: control.StateSpace | control.TransferFunction, *, name: str = "",
                        rtol: float = 1e-4) -> TwoMassJoint:
        """The joint of any realisation of the (4.5) transfer functions.

        ``sys`` is a continuous-time :class:`control.StateSpace` or
        :class:`control.TransferFunction` with input ``'tau'`` (motor torque, Nm;
        a single input may keep its default name) and optionally ``'load'`` (load
        torque on the arm, Nm), output ``'phi1'`` (motor angle, rad) and
        optionally ``'phi2'`` (arm angle).  Any coordinates are accepted: the
        thetas come from the transfer-function coefficients (common factors
        cancelled first), see :func:`forcekit.models.two_mass_from_lti`, which
        also reports the discrepancy.  ``tau -> phi1`` alone fixes six thetas;
        the seventh comes from the load input, the arm-angle output or, with
        neither, the consistency relation th6/th2 = th7/th1.  A system already
        in the (4.5) coordinates is read exactly, consistent or not.

        Raises
        ------
        ParameterError
            Naming why the system is not of the (4.5) structure (its type, the
            inputs or outputs, the order or relative degree of ``tau -> phi1``, a
            missing integrator, a channel differing by more than ``rtol``) and,
            for a 4-state SISO realisation, the first (0-based) entry that leaves
            the (4.5) coordinates.

        References
        ----------
        Henriksson 2000, eqs. (4.4)-(4.6).
        """
        from ._lti_plant import two_mass_from_lti

        return two_mass_from_lti(sys, rtol=rtol, name=name).joint

    @classmethod
    def _from_exact_realisation(cls, sys: control.StateSpace, *, name: str = "") -> TwoMassJoint:
        """Read th1..th7 from a 4-state SISO system in the coordinates of (4.5).

        Structural entries (fixed zeros and ones, A[1,2] = -A[1,0],
        A[3,2] = -A[3,0], B = [0, th4, 0, 0], C = [1, 0, 0, 0], D = 0) must hold
        to a relative tolerance of 1e-9 of the largest entry of A; else a
        ParameterError names the first (0-based) entry that breaks it.
        """
        import control

        if not isinstance(sys, control.StateSpace):
            raise _fail("sys", type(sys).__name__, "a control.StateSpace")
        A, B, C, D = (np.asarray(m, dtype=float) for m in (sys.A, sys.B, sys.C, sys.D))
        if A.shape != (4, 4) or B.shape != (4, 1) or C.shape != (1, 4) or D.shape != (1, 1):
            raise _fail("sys", f"<{sys.nstates} states, {sys.ninputs} in, {sys.noutputs} out>",
                        "4 states, 1 input, 1 output")
        tol = _STRUCT_RTOL * max(1.0, float(np.abs(A).max()))
        checks = [("A", i, j, float(i == 0 and j == 1 or i == 2 and j == 3))
                  for i in (0, 2) for j in range(4)]
        checks += [("A", 1, 2, -A[1, 0]), ("A", 3, 2, -A[3, 0]), ("D", 0, 0, 0.0)]
        checks += [("B", i, 0, 0.0) for i in (0, 2, 3)]
        checks += [("C", 0, j, float(j == 0)) for j in range(4)]
        mats = {"A": A, "B": B, "C": C, "D": D}
        for m, i, j, want in checks:
            if abs(mats[m][i, j] - want) > tol:
                raise _fail(f"sys.{m}[{i},{j}]", float(mats[m][i, j]),
                            f"{want:g} (structure of Henriksson 2000, eq. (4.5))")
        th2, th6 = -A[1, 3], A[3, 1]
        theta = (A[1, 0], th2, A[1, 1] - th2, B[1, 0], A[3, 3] + th6, th6, A[3, 0])
        return cls(theta, name=name)

    @classmethod
    def from_transfer_parameters(cls, tp: TransferParameters, *, name: str = "") -> TwoMassJoint:
        """Solve the coefficient matching (4.6) for a physically consistent theta.

        (4.6) gives six equations for seven thetas; the consistency relation
        th6 th1 = th7 th2 is added as the seventh.  Writing rho = J1/J2
        (th1 = -th7/rho, th2 = -th6/rho) the system reduces exactly to a
        quadratic in rho, so it is solved in closed form instead of iteratively:
        no start value is needed.  For complex zeros (zz < 1) the quadratic has
        exactly one positive root.  The thesis used (4.6) only to obtain initial
        values for the ``pem`` estimation, not as the final model.

        Raises
        ------
        ParameterError
            If no positive rho (no inertia ratio) solves the equations.

        References
        ----------
        Henriksson 2000, eqs. (4.4), (4.6).
        """
        e, c = tp.wz ** 2, 2.0 * tp.zz * tp.wz
        inv_T = 1.0 / tp.T
        a3 = 2 * tp.zp * tp.wp + inv_T
        a2 = tp.wp ** 2 + 2 * tp.zp * tp.wp * inv_T
        a1 = tp.wp ** 2 * inv_T
        q = a3 - c - a1 / e                       # = (d - D2)/J1 for a physical model
        beta = e - c * (c - a3) - a2 - q * c / 2
        rhos = np.roots([-q * q / 4, beta, e - c * c / 4])
        candidates = []
        for rho in (float(r.real) for r in rhos if abs(r.imag) <= 1e-9 * abs(r) and r.real > 0):
            th5 = (rho * q - c) / 2               # = -D2/J2
            th6 = th5 + c
            th2 = -th6 / rho                      # consistency: th2 = th6 th1 / th7
            th3 = c - a3 - th2
            nonphysical = th2 > 0 or th3 > 0 or th5 > 0
            candidates.append((nonphysical, (-e / rho, th2, th3, tp.K, th5, th6, e)))
        if not candidates:
            raise _fail("TransferParameters", tp, "parameters of a two-mass joint "
                        f"(no positive inertia ratio J1/J2 solves (4.6); roots {rhos})")
        candidates.sort(key=lambda ct: ct[0])    # prefer nonnegative frictions
        return cls(candidates[0][1], name=name)

    def with_name(self, name: str) -> TwoMassJoint:
        """Copy with another name."""
        return dataclasses.replace(self, name=name)

    @property
    def A(self) -> np.ndarray:
        """System matrix (4, 4) of Henriksson 2000, eq. (4.5), read-only."""
        t1, t2, t3, _, t5, t6, t7 = self.theta
        return self._frozen([[0.0, 1.0, 0.0, 0.0], [t1, t2 + t3, -t1, -t2],
                             [0.0, 0.0, 0.0, 1.0], [t7, t6, -t7, t5 - t6]])

    @property
    def B(self) -> np.ndarray:
        """Torque input column (4,) = [0, th4, 0, 0] (rad/(Nm s^2)), read-only."""
        return self._frozen([0.0, self.theta[3], 0.0, 0.0])

    @property
    def C(self) -> np.ndarray:
        """Output row (4,) = [1, 0, 0, 0]: the motor angle is measured."""
        return self._frozen([1.0, 0.0, 0.0, 0.0])

    @property
    def D(self) -> float:
        """Direct feedthrough, 0.0."""
        return 0.0

    @property
    def B_load(self) -> np.ndarray:
        """Column (4,) = [0, 0, 0, -1/J2] for a load torque (Nm) acting on the arm.

        A positive load torque decelerates the arm.  1/J2 is taken from the
        stiffness route, 1/J2 = th7/k = -th7 th4 / th1, as in :meth:`physical`.
        """
        t1, t4, t7 = self.theta[0], self.theta[3], self.theta[6]
        return self._frozen([0.0, 0.0, 0.0, t7 * t4 / t1])

    @staticmethod
    def _frozen(values: list) -> np.ndarray:
        arr = np.array(values, dtype=float)
        arr.setflags(write=False)
        return arr

    @property
    def consistency_residual(self) -> float:
        """Relative mismatch of th6/th2 = th7/th1 (Henriksson 2000, eq. (4.5)).

        ``|th6 th1 - th7 th2| / max(|th6 th1|, |th7 th2|)``: 0 for a physical
        model, also for d = 0 (th2 = th6 = 0, the relation holds trivially);
        at most 2; to first order the relative difference of the two J1/J2.
        """
        t1, t2, t6, t7 = self.theta[0], self.theta[1], self.theta[5], self.theta[6]
        lhs, rhs = t6 * t1, t7 * t2
        scale = max(abs(lhs), abs(rhs))
        return 0.0 if scale == 0.0 else abs(lhs - rhs) / scale

    def is_consistent(self, rtol: float = 1e-9) -> bool:
        """True if :attr:`consistency_residual` <= ``rtol``."""
        return self.consistency_residual <= nonnegative("rtol", rtol)

    def physical(self) -> PhysicalParameters:
        """Physical parameters: J1 = 1/th4, k = -th1 J1, d = -th2 J1, D1 = -th3 J1,
        J2 = k/th7, D2 = -th5 J2.

        J2 comes from the stiffness route and d from the motor side; for an
        inconsistent theta a :class:`ModelConsistencyWarning` is issued.

        Raises
        ------
        ParameterError
            If the implied d, D1 or D2 is negative.

        References
        ----------
        Henriksson 2000, eq. (4.5).
        """
        t1, t2, t3, t4, t5, _, t7 = self.theta
        if not self.is_consistent():
            warnings.warn(
                f"{self._label()}: th6/th2 = th7/th1 is violated (relative mismatch "
                f"{self.consistency_residual:.3g}); J2 was taken from the stiffness route "
                "(J2 = k/th7) and d from the motor side (d = -th2 J1)",
                ModelConsistencyWarning, stacklevel=2)
        J1 = 1.0 / t4
        k = -t1 * J1
        J2 = k / t7
        return PhysicalParameters(J1=J1, J2=J2, k=k, d=-t2 * J1 + 0.0, D1=-t3 * J1 + 0.0,
                                  D2=-t5 * J2 + 0.0)

    def consistency_report(self) -> str:
        """Human-readable check of th6/th2 = th7/th1 (= -J1/J2), both J2 routes."""
        t1, t2, t4, t6, t7 = (self.theta[i] for i in (0, 1, 3, 5, 6))
        J1, k, d = 1.0 / t4, -t1 / t4, -t2 / t4
        left = f"{t6:g}/{t2:g} = {t6 / t2:.6g}" if t2 != 0 else f"{t6:g}/{t2:g} (undefined)"
        J2_damp = f"{d / t6:.6g} kg m^2" if t6 != 0 else "undefined (th6 = 0)"
        verdict = "consistent" if self.is_consistent() else "NOT consistent"
        return "\n".join([
            f"{self._label()}: relation th6/th2 = th7/th1 (= -J1/J2), Henriksson 2000, eq. (4.5)",
            f"  damping side   th6/th2 = {left}",
            f"  stiffness side th7/th1 = {t7:g}/{t1:g} = {t7 / t1:.6g}",
            f"  relative mismatch = {self.consistency_residual:.3g} -> {verdict} (rtol 1e-9)",
            f"  J1 = 1/th4 = {J1:.6g} kg m^2",
            f"  J2 from stiffness k/th7 = {k / t7:.6g} kg m^2; J2 from damping d/th6 = {J2_damp}",
        ])

    def _label(self) -> str:
        return self.name or "TwoMassJoint"

    def to_statespace(self) -> control.StateSpace:
        """State-space system tau (Nm) -> phi1 (rad) of Henriksson 2000, eq. (4.5).

        The system keeps python-control's default name: :attr:`name` is free text
        and may hold characters ('.') that python-control rejects in names.
        """
        import control

        return control.ss(self.A, self.B.reshape(4, 1), self.C.reshape(1, 4), [[self.D]],
                          inputs=["tau"], outputs=["phi1"], states=list(self.state_names))

    def _cubic(self) -> tuple[float, float, float]:
        # Denominator of (4.5) is s (s^3 + a3 s^2 + a2 s + a1), eq. (4.6).
        t1, t2, t3, _, t5, t6, t7 = self.theta
        return (-t2 - t3 - t5 + t6,
                -t1 + t2 * t5 - t3 * t6 + t7 + t3 * t5,
                -t3 * t7 + t1 * t5)

    def transfer_function(self) -> control.TransferFunction:
        """Motor torque (Nm) -> motor angle (rad), Henriksson 2000, eqs. (4.4)-(4.6).

        ``th4 (s^2 + (th6 - th5) s + th7) / (s (s^3 + a3 s^2 + a2 s + a1))``.
        """
        import control

        t4, t5, t6, t7 = self.theta[3:]
        return control.tf([t4, t4 * (t6 - t5), t4 * t7], [1.0, *self._cubic(), 0.0],
                          inputs="tau", outputs="phi1")

    def transfer_parameters(self) -> TransferParameters:
        """K, T, zz, wz, zp, wp of (4.4) from the actual numerator and denominator.

        Raises
        ------
        ParameterError
            If the cubic factor of the denominator has no complex root pair.

        References
        ----------
        Henriksson 2000, eqs. (4.4), (4.6).
        """
        t4, t5, t6, t7 = self.theta[3:]
        a3, a2, a1 = self._cubic()
        roots = np.roots([1.0, a3, a2, a1])
        pair = [r for r in roots if r.imag > 1e-9 * abs(r)]
        if not pair:
            raise _fail(f"{self._label()} poles", roots.real.tolist(),
                        "a complex pole pair (form (4.4) of Henriksson 2000)")
        wp = float(abs(pair[0]))
        wz = math.sqrt(t7)
        # The real root is -1/T; a1 = wp^2/T gives it without cancellation.
        T = wp ** 2 / a1 if a1 != 0 else math.inf
        return TransferParameters(K=t4, T=T, zz=(t6 - t5) / (2 * wz), wz=wz,
                                  zp=float(-pair[0].real) / wp, wp=wp)

    @property
    def natural_frequencies(self) -> tuple[float, float]:
        """(wz, wp): natural frequencies of zeros and complex poles (rad/s)."""
        tp = self.transfer_parameters()
        return tp.wz, tp.wp

    @property
    def damping_ratios(self) -> tuple[float, float]:
        """(zz, zp): damping ratios of zeros and complex poles (-)."""
        tp = self.transfer_parameters()
        return tp.zz, tp.zp

    def __repr__(self) -> str:
        th = ", ".join(f"{t:.6g}" for t in self.theta)
        return f"TwoMassJoint(theta=({th}), name={self.name!r})"
