"""Grey-box continuous-time prediction-error fit of the two-mass joint (thesis sec. 4.4).

The thesis estimated the continuous model (4.5) with MATLAB's ``pem`` on data
sampled at 5 ms: the model is sampled exactly (zero-order hold) at the data's
sample time inside the fit, so the parameters keep their continuous-time,
physical meaning (Appendix B.2: ``mf2th(..., 'c', ...)``, ``c2d`` in the
model function, no noise model ``K = 0``, initial state
``x0 = [par8, 0, par8, 0]``).  :class:`TwoMassPEM` does the same:

* ``parameterisation="physical"`` (default): the six identifiable physical
  parameters (J1, J2, k, d, D1, D2): inertias and stiffness as logarithms,
  dampings linearly with the bound >= 0;
* ``parameterisation="theta"``: the thesis' seven free thetas of (4.5).  From
  the motor angle alone one direction of these is not identifiable (see
  :func:`~forcekit.identification.two_mass_identifiability`), so the fit
  lands somewhere on a line of equally good models and the standard deviations
  along that line are infinite;
* ``method="output-error"`` (default, the thesis' ``K = 0``): the criterion is
  the simulation error;
* ``method="innovation"``: the one-step prediction error of the steady-state
  Kalman predictor (see :class:`TwoMassPEM` for the noise model);
* ``estimate_x0=True``: the thesis' par(8), a common initial angle of motor and
  arm, ``x0 = [x0, 0, x0, 0]``.  That state is an equilibrium of (4.5) for any
  theta (A [1, 0, 1, 0]^T = 0), so it is exactly a constant offset of the
  output.

The model output is computed by :func:`scipy.signal.lfilter` on the discrete
transfer function of the exactly sampled model (compiled, a few tens of
microseconds for 5000 samples); the Jacobian by finite differences in the
optimised coordinates (forward inside the optimiser, central for the
covariance); the optimiser is :func:`scipy.optimize.least_squares`
(trust-region reflective, bounds allowed).

References
----------
Henriksson 2000, sec. 4.4, eqs. (4.3)-(4.7), Appendix B.2.
L. Ljung, *System Identification: Theory for the User*, 2nd ed., 1999, sec. 4.3
(continuous-time grey-box models sampled inside the fit), eq. (4.86) (innovation
form), sec. 9.3 and eq. (9.18) (covariance lambda (J^T J)^-1).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np
from scipy import linalg, optimize, signal

from .._core.errors import ParameterError
from .._core.expm import expm_scaled
from .._core.validate import _fail, frozen
from ..models import PhysicalParameters, TransferParameters, TwoMassJoint
from ._arx import fit_percent_value
from ._base import Estimator
from ._identifiability import PHYSICAL_NAMES, THETA_NAMES

__all__ = ["TwoMassPEM", "sample_two_mass", "simulate_two_mass"]

_PARAMETERISATIONS = ("physical", "theta")
_METHODS = ("output-error", "innovation")
#: Singular values of the scaled Jacobian below this fraction of the largest are zero.
_RANK_RTOL = 1e-7
_NOISE_RATIO_BOUNDS = (1e-12, 1e12)
#: Physical parameters optimised as logarithms; the dampings d, D1, D2 are optimised
#: linearly (scaled) with the bound >= 0: the data fix sums such as D1 + D2 (the rigid
#: time constant T = (J1 + J2)/(D1 + D2)) and leave the split to weak effects, a
#: straight valley in linear coordinates but a curved one in logarithms.
_LOG_PHYSICAL = ("J1", "J2", "k")
_DAMPINGS = ("d", "D1", "D2")


# --- the sampled model -----------------------------------------------------------------

def _matrices(theta) -> tuple[np.ndarray, np.ndarray]:
    t1, t2, t3, t4, t5, t6, t7 = theta
    A = np.array([[0.0, 1.0, 0.0, 0.0], [t1, t2 + t3, -t1, -t2], [0.0, 0.0, 0.0, 1.0],
                  [t7, t6, -t7, t5 - t6]])
    return A, np.array([0.0, t4, 0.0, 0.0])


def sample_two_mass(theta, Ts: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold sampling of (4.5).

    ``expm([[A, B], [0, 0]] Ts) = [[Phi, Gam], [0, 1]]``.

    The exponential is forcekit's compiled scaling-and-squaring routine
    (:func:`forcekit._core.expm.expm_scaled`, plain loops): called some
    hundred times per fit on a 5 x 5 matrix, it stays a few microseconds where
    a BLAS-based exponential can stall on thread hand-offs.

    Returns
    -------
    Phi : ndarray (4, 4)
    Gam : ndarray (4,)

    References
    ----------
    Åström & Wittenmark, *Computer-Controlled Systems*, 3rd ed., 1997, sec. 2.3.
    """
    A, B = _matrices(theta.theta if hasattr(theta, "theta") else theta)
    M = np.zeros((5, 5))
    M[:4, :4] = A
    M[:4, 4] = B
    E = expm_scaled(M, float(Ts))
    return E[:4, :4], E[:4, 4]


_C = np.array([[1.0, 0.0, 0.0, 0.0]])


def _tf(Phi: np.ndarray, G: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    num, den = signal.ss2tf(Phi, G.reshape(4, 1), _C, np.zeros((1, 1)))
    return num[0], den


def simulate_two_mass(theta, Ts: float, u, x0=None) -> np.ndarray:
    """Motor angle of (4.5) under a held torque ``u`` (ZOH), from ``x0`` (default rest at 0).

    ``y[k] = C x[k]``, ``x[k+1] = Phi x[k] + Gam u[k]`` (exact sampling), computed
    with :func:`scipy.signal.lfilter` on the discrete transfer function plus the
    free response of ``x0``.
    """
    Phi, Gam = sample_two_mass(theta, Ts)
    u = np.asarray(u, dtype=float).ravel()
    b, a = _tf(Phi, Gam)
    y = signal.lfilter(b, a, u)
    if x0 is not None:
        y = y + _free_response(Phi, np.asarray(x0, dtype=float).reshape(4), u.size)
    return y


def _free_response(Phi: np.ndarray, x0: np.ndarray, N: int) -> np.ndarray:
    """C Phi^k x0, k = 0..N-1 (an impulse through C (zI - Phi)^-1 x0 z)."""
    b, a = _tf(Phi, x0)
    imp = np.zeros(N + 1)
    imp[0] = 1.0
    return signal.lfilter(b, a, imp)[1:]


def _free_basis(Phi: np.ndarray, N: int) -> np.ndarray:
    """(N, 4): the free responses of the four unit initial states."""
    return np.column_stack([_free_response(Phi, e, N) for e in np.eye(4)])


def _kalman_gain(Phi: np.ndarray, Gam: np.ndarray, ratio: float) -> np.ndarray:
    """Steady-state one-step predictor gain for torque noise of variance ``ratio`` (R = 1).

    Noise model: ``x[k+1] = Phi x[k] + Gam (u[k] + w[k])``, ``y[k] = C x[k] + v[k]``,
    ``var w / var v = ratio``: Q = ratio Gam Gam^T, R = 1; P from the discrete
    Riccati equation, K = Phi P C^T / (C P C^T + R).
    """
    Q = ratio * np.outer(Gam, Gam)
    P = linalg.solve_discrete_are(Phi.T, _C.T, Q, np.eye(1))
    S = float((_C @ P @ _C.T)[0, 0]) + 1.0
    return (Phi @ P @ _C.T).ravel() / S


def _predict(Phi: np.ndarray, Gam: np.ndarray, K: np.ndarray, u: np.ndarray,
             y: np.ndarray) -> np.ndarray:
    """One-step predictions C xhat[k|k-1] of the predictor
    ``xhat[k+1] = (Phi - K C) xhat[k] + Gam u[k] + K y[k]`` from xhat[0] = 0."""
    F = Phi - np.outer(K, _C[0])
    bu, a = _tf(F, Gam)
    by, _ = _tf(F, K)
    return signal.lfilter(bu, a, u) + signal.lfilter(by, a, y)


# --- parameterisations -------------------------------------------------------------------

def _theta_from(kind: str, p: np.ndarray) -> tuple[float, ...]:
    if kind == "theta":
        return tuple(float(x) for x in p[:7])
    J1, J2, k, d, D1, D2 = p[:6]
    return (-k / J1, -d / J1, -D1 / J1, 1 / J1, -D2 / J2, d / J2, k / J2)


def _consistent(model: TwoMassJoint) -> TwoMassJoint:
    """The model itself if consistent, else the consistent joint with its transfer function."""
    if model.is_consistent(1e-9):
        return model
    return TwoMassJoint.from_transfer_parameters(model.transfer_parameters(), name=model.name)


class TwoMassPEM(Estimator):
    """Grey-box prediction-error estimator of the two-mass joint, continuous time.

    An :class:`~forcekit.identification.Estimator`; :meth:`score` is the
    simulation fit (%) of :meth:`fit_percent`.

    Parameters
    ----------
    parameterisation : {'physical', 'theta'}
        'physical': J1, J2, k, d, D1, D2; J1, J2, k are optimised as
        logarithms (they stay positive), the dampings d, D1, D2 linearly with
        the default bounds [0, inf) (the data fix sums such as D1 + D2, a
        straight valley in linear coordinates).  'theta': th1..th7 of (4.5),
        free as in the thesis (one direction unidentifiable).
    method : {'output-error', 'innovation'}
        'output-error': minimise the simulation error (thesis: K = 0).
        'innovation': minimise the one-step prediction error of the
        steady-state Kalman predictor of the noise model

            x[k+1] = Phi x[k] + Gam (u[k] + w[k]),   y[k] = C x[k] + v[k],

        a torque disturbance w held over each sample (entering like the input)
        and white measurement noise v, with the noise ratio
        ``lambda = var(w) / var(v)`` (Nm^2 / rad^2).  The predictor gain comes
        from the discrete Riccati equation with Q = lambda Gam Gam^T, R = 1;
        lambda is estimated (as a logarithm, within 1e-12..1e12) unless
        ``noise_ratio`` is given.
    estimate_x0 : bool
        Estimate the thesis' par(8): the initial state ``[x0, 0, x0, 0]`` (an
        equilibrium, i.e. a constant offset of the angle).  Otherwise the
        record starts at rest at 0.
    bounds : mapping name -> (low, high), optional
        Bounds in natural units for any of the parameters (including 'x0' and
        'noise_ratio'); for the physical parameters ``low`` >= 0.  Default:
        d, D1, D2 in [0, inf), noise_ratio in [1e-12, 1e12], others free.
    initial : TwoMassJoint, PhysicalParameters, TransferParameters or mapping, optional
        Start values.  A mapping gives every model parameter by name and may
        add 'x0' and 'noise_ratio'.  An inconsistent TwoMassJoint (such as the
        preset (4.7)) is replaced, for the physical form, by the consistent
        joint with the same transfer function.  Default: read off the data by
        :func:`~forcekit.identification.initial_model` (frequency response,
        resonances, (4.6)).
    noise_ratio : float, optional
        Fixed lambda for ``method='innovation'`` (not estimated then).
    max_nfev : int
        Largest number of residual evaluations of the optimiser.
    tol : float
        ``ftol``, ``xtol`` and ``gtol`` of :func:`scipy.optimize.least_squares`.

    Attributes
    ----------
    model_ : TwoMassJoint
        The fitted joint.
    params_ : dict
        name -> value in natural units (the model's parameters, then 'x0' and
        'noise_ratio' where estimated).
    std_ : dict
        name -> standard deviation; ``inf`` along unidentifiable directions.
    covariance_ : ndarray (n, n)
        ``sigma^2 (J^T J)^-1`` in natural units, J the Jacobian of the residuals
        at the optimum, sigma^2 = ``noise_variance_``; order ``param_names_``.
    param_names_ : tuple of str
    noise_variance_ : float
        ``sum(e^2) / (N - n)``.
    x0_ : ndarray (4,)
        Initial state used in the fit.
    predictor_gain_ : ndarray (4,)
        Steady-state predictor gain (zeros for output error).
    noise_ratio_ : float or None
    jacobian_rank_ : int
        Rank of the Jacobian at the optimum: the number of parameters less the
        structurally unidentifiable directions (those of the transfer function,
        :func:`~forcekit.identification.structural_identifiability`: one for
        the theta form) and any numerically null one (singular values below
        1e-7 of the largest).
    null_space_ : ndarray (n - rank, n)
        Those directions (orthonormal rows, in the optimiser's coordinates:
        relative changes for log parameters, changes scaled by the start value
        otherwise).  Standard deviations of parameters with a component along
        them are ``inf``.
    singular_values_ : ndarray
        Of the Jacobian restricted to the identifiable directions.
    initial_params_ : dict
        Start values.
    nfev_, cost_, converged_, message_ :
        From the optimiser; ``cost_`` = ``sum(e^2) / 2``.

    References
    ----------
    Henriksson 2000, sec. 4.4 and Appendix B.2; Ljung 1999, secs. 4.3, 7.2, 9.3.

    Examples
    --------
    >>> pem = TwoMassPEM().fit(data)                          # doctest: +SKIP
    >>> pem.params_["J1"], pem.std_["J1"], pem.fit_percent(validation)   # doctest: +SKIP
    """

    def __init__(self, parameterisation: str = "physical", method: str = "output-error",
                 estimate_x0: bool = False, bounds: Mapping[str, tuple[float, float]] | None = None,
                 initial: Any = None, noise_ratio: float | None = None, max_nfev: int = 300,
                 tol: float = 1e-10) -> None:
        if parameterisation not in _PARAMETERISATIONS:
            raise _fail("TwoMassPEM.parameterisation", parameterisation, "'physical' or 'theta'")
        if method not in _METHODS:
            raise _fail("TwoMassPEM.method", method, "'output-error' or 'innovation'")
        if not isinstance(estimate_x0, bool):
            raise _fail("TwoMassPEM.estimate_x0", estimate_x0, "True or False")
        if noise_ratio is not None:
            if not (isinstance(noise_ratio, (int, float)) and math.isfinite(noise_ratio)
                    and noise_ratio > 0):
                raise _fail("TwoMassPEM.noise_ratio", noise_ratio, "a number > 0 or None")
            if method != "innovation":
                raise _fail("TwoMassPEM.noise_ratio", noise_ratio,
                            "None for method='output-error' (no noise model)")
        if isinstance(max_nfev, bool) or not isinstance(max_nfev, int) or max_nfev < 1:
            raise _fail("TwoMassPEM.max_nfev", max_nfev, "an integer >= 1")
        if not (isinstance(tol, (int, float)) and 0 < tol < 1):
            raise _fail("TwoMassPEM.tol", tol, "a number in (0, 1)")
        # stored as given (Estimator); a mapping is read, never changed
        self.parameterisation = parameterisation
        self.method = method
        self.estimate_x0 = estimate_x0
        self.bounds = bounds if bounds is None or isinstance(bounds, Mapping) else dict(bounds)
        self.initial = initial
        self.noise_ratio = noise_ratio
        self.max_nfev = max_nfev
        self.tol = tol
        self._names()                      # validates the bound names early
        if self.bounds is not None:
            self._check_bounds()

    # --- layout of the parameter vector -------------------------------------------
    def _model_names(self) -> tuple[str, ...]:
        return PHYSICAL_NAMES if self.parameterisation == "physical" else THETA_NAMES

    def _names(self) -> tuple[str, ...]:
        names = list(self._model_names())
        if self.estimate_x0:
            names.append("x0")
        if self.method == "innovation" and self.noise_ratio is None:
            names.append("noise_ratio")
        return tuple(names)

    def _is_log(self) -> np.ndarray:
        return np.array([(self.parameterisation == "physical" and n in _LOG_PHYSICAL)
                         or n == "noise_ratio" for n in self._names()])

    def _check_bounds(self) -> None:
        names = self._names()
        for key, pair in self.bounds.items():
            if key not in names:
                raise _fail("TwoMassPEM.bounds", key, f"one of {', '.join(names)}")
            try:
                lo, hi = (float(x) for x in pair)
            except (TypeError, ValueError):
                raise _fail(f"TwoMassPEM.bounds[{key!r}]", pair, "a pair (low, high)") from None
            if not lo < hi or math.isnan(lo) or math.isnan(hi):
                raise _fail(f"TwoMassPEM.bounds[{key!r}]", pair, "low < high")
            if (key in PHYSICAL_NAMES and self.parameterisation == "physical"
                    or key == "noise_ratio") and lo < 0:
                raise _fail(f"TwoMassPEM.bounds[{key!r}]", pair, "low >= 0 (a positive parameter)")

    # --- start values -------------------------------------------------------------------
    def _initial_values(self, u: np.ndarray, y: np.ndarray, Ts: float, data: Any) -> np.ndarray:
        init = self.initial
        extra: dict[str, float] = {}
        if init is None:
            from ._initial import initial_model

            try:
                init = initial_model(data)
            except ParameterError as exc:
                raise ParameterError(f"TwoMassPEM.fit: no start values could be read off the data "
                                     f"({exc}); pass initial=...") from None
        if isinstance(init, TransferParameters):
            init = TwoMassJoint.from_transfer_parameters(init)
        if isinstance(init, PhysicalParameters):
            init = TwoMassJoint.from_physical(*(getattr(init, n) for n in PHYSICAL_NAMES))
        if isinstance(init, TwoMassJoint):
            if self.parameterisation == "theta":
                values = list(init.theta)
            else:
                p = _consistent(init).physical()
                values = [getattr(p, n) for n in PHYSICAL_NAMES]
        elif isinstance(init, Mapping):
            missing = [n for n in self._model_names() if n not in init]
            unknown = [k for k in init if k not in (*self._model_names(), "x0", "noise_ratio")]
            if missing or unknown:
                raise _fail("TwoMassPEM.initial", dict(init),
                            f"values for {', '.join(self._model_names())} (optionally x0, "
                            f"noise_ratio); missing {missing}, unknown {unknown}")
            values = [float(init[n]) for n in self._model_names()]
            extra = {k: float(init[k]) for k in ("x0", "noise_ratio") if k in init}
        else:
            raise _fail("TwoMassPEM.initial", init, "None, a TwoMassJoint, PhysicalParameters, "
                        "TransferParameters or a mapping of start values")
        if self.estimate_x0:
            values.append(extra.get("x0", float(y[0])))
        if "noise_ratio" in self._names():
            values.append(extra.get("noise_ratio", 1.0))
        values = np.array(values, dtype=float)
        if not np.all(np.isfinite(values)):
            raise _fail("TwoMassPEM.initial", values.tolist(), "finite start values")
        logs = self._is_log()
        if np.any(values[logs] <= 0):
            bad = [n for n, x, lg in zip(self._names(), values, logs) if lg and x <= 0]
            raise _fail("TwoMassPEM.initial", dict(zip(self._names(), values.tolist())),
                        f"positive start values for {', '.join(bad)}")
        return values

    # --- coordinates z of the optimiser -----------------------------------------------------
    def _to_z(self, p: np.ndarray) -> np.ndarray:
        logs = self._is_log()
        return np.where(logs, np.log(np.where(logs, p, 1.0)), p / self._scale)

    def _from_z(self, z: np.ndarray) -> np.ndarray:
        logs = self._is_log()
        return np.where(logs, np.exp(np.where(logs, z, 0.0)), z * self._scale)

    def _dp_dz(self, p: np.ndarray) -> np.ndarray:
        return np.where(self._is_log(), p, self._scale)

    def _z_bounds(self, p0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        names = self._names()
        lo = np.full(len(names), -np.inf)
        hi = np.full(len(names), np.inf)
        given = dict(self.bounds or {})
        if "noise_ratio" in names and "noise_ratio" not in given:
            given["noise_ratio"] = _NOISE_RATIO_BOUNDS
        if self.parameterisation == "physical":
            for n in _DAMPINGS:
                given.setdefault(n, (0.0, math.inf))
        logs = self._is_log()
        for i, n in enumerate(names):
            if n not in given:
                continue
            a, b = (float(x) for x in given[n])
            if logs[i]:
                lo[i] = math.log(a) if a > 0 else -np.inf
                hi[i] = math.log(b) if math.isfinite(b) else np.inf
            else:
                lo[i], hi[i] = a / self._scale[i], b / self._scale[i]
            if not (a <= p0[i] <= b):
                raise _fail(f"TwoMassPEM: start value of {n}", float(p0[i]),
                            f"a value within its bounds ({a:g}, {b:g})")
        return lo, hi

    # --- residuals ---------------------------------------------------------------------
    def _split(self, p: np.ndarray) -> tuple[tuple[float, ...], float, float | None]:
        names = self._names()
        theta = _theta_from(self.parameterisation, p)
        x0 = float(p[names.index("x0")]) if "x0" in names else 0.0
        if self.method != "innovation":
            ratio = None
        elif "noise_ratio" in names:
            ratio = float(p[names.index("noise_ratio")])
        else:
            ratio = float(self.noise_ratio)
        return theta, x0, ratio

    def _output(self, p: np.ndarray, u: np.ndarray, y: np.ndarray, Ts: float) -> np.ndarray:
        theta, x0, ratio = self._split(p)
        Phi, Gam = sample_two_mass(theta, Ts)
        if ratio is None:
            b, a = _tf(Phi, Gam)
            return signal.lfilter(b, a, u) + x0
        K = _kalman_gain(Phi, Gam, ratio)
        return _predict(Phi, Gam, K, u, y - x0) + x0

    def _residuals_z(self, z, u, y, Ts) -> np.ndarray:
        try:
            with np.errstate(all="ignore"):
                e = y - self._output(self._from_z(z), u, y, Ts)
        except (ValueError, np.linalg.LinAlgError, ParameterError):
            e = np.full(y.size, 1e150)
        if not np.all(np.isfinite(e)):
            e = np.full(y.size, 1e150)
        self._last = (z.copy(), e)
        return e

    def _jacobian_z(self, z, u, y, Ts, central: bool = False) -> np.ndarray:
        """Finite-difference Jacobian of the residuals in z.

        Forward differences with the step ``1e-6 max(1, |z_j|)`` inside the
        optimiser (it evaluates the residuals at z just before); central
        differences with ``eps^(1/3) max(1, |z_j|)`` for the covariance.
        """
        J = np.empty((y.size, z.size))
        last = getattr(self, "_last", None)
        if not central and last is not None and np.array_equal(last[0], z):
            e0 = last[1]
        elif not central:
            e0 = self._residuals_z(z, u, y, Ts)
        for j in range(z.size):
            h = (np.finfo(float).eps ** (1 / 3) if central else 1e-6) * max(1.0, abs(z[j]))
            hi = z.copy()
            hi[j] += h
            if central:
                lo = z.copy()
                lo[j] -= h
                J[:, j] = (self._residuals_z(hi, u, y, Ts)
                           - self._residuals_z(lo, u, y, Ts)) / (2 * h)
            else:
                J[:, j] = (self._residuals_z(hi, u, y, Ts) - e0) / h
        return J

    # --- fit ---------------------------------------------------------------------------
    def fit(self, data: Any) -> TwoMassPEM:
        """Fit to ``data`` (IODataset: torque in Nm -> motor angle in rad); returns self.

        Raises
        ------
        ParameterError
            Data that are not single-input single-output, non-finite samples,
            fewer samples than ten per parameter, bad start values or bounds.
        """
        u, y, Ts = _siso(data, "TwoMassPEM.fit")
        names = self._names()
        if y.size < 10 * len(names):
            raise _fail("TwoMassPEM.fit: data.N", y.size,
                        f"at least {10 * len(names)} samples (ten per parameter)")
        p0 = self._initial_values(u, y, Ts, data)
        self._scale = np.where(self._is_log(), 1.0, np.where(p0 != 0, np.abs(p0),
                                                           max(float(np.std(y)), 1.0)))
        lo, hi = self._z_bounds(p0)
        z0 = np.clip(self._to_z(p0), lo, hi)
        tol = float(self.tol)
        res = optimize.least_squares(
            self._residuals_z, z0, jac=self._jacobian_z, bounds=(lo, hi), args=(u, y, Ts),
            method="trf", x_scale=1.0, ftol=tol, xtol=tol, gtol=tol,
            max_nfev=self.max_nfev)
        z = res.x
        p = self._from_z(z)
        e = self._residuals_z(z, u, y, Ts)
        if not np.all(np.abs(e) < 1e149):
            raise ParameterError("TwoMassPEM.fit: the model output is not finite at the optimum "
                                 "(unstable or non-physical parameters): try other start values")
        J = self._jacobian_z(z, u, y, Ts, central=True)
        N, n = J.shape
        sigma2 = float(e @ e) / max(N - n, 1)
        structural = self._structural_null(p)
        cov_z, null, s = _covariance(J, sigma2, structural)
        rank = n - null.shape[0]
        D = self._dp_dz(p)
        cov = cov_z * np.outer(D, D)
        std = np.sqrt(np.clip(np.diag(cov), 0.0, None))
        if null.size:
            along = np.abs(null).max(axis=0) > 1e-6
            std = np.where(along, np.inf, std)
            cov[along, :] = np.inf
            cov[:, along] = np.inf
        theta, x0, ratio = self._split(p)
        if self.parameterisation == "physical":
            model = TwoMassJoint.from_physical(*p[:6], name="grey-box PEM (physical)")
        else:
            model = TwoMassJoint.from_theta(theta, name="grey-box PEM (theta)")
        Phi, Gam = sample_two_mass(theta, Ts)
        self.model_ = model
        self.param_names_ = names
        self.params_ = {k: float(x) for k, x in zip(names, p)}
        self.std_ = {k: float(x) for k, x in zip(names, std)}
        self.covariance_ = frozen(cov)
        self.noise_variance_ = sigma2
        self.x0_ = frozen([x0, 0.0, x0, 0.0])
        self.noise_ratio_ = ratio
        self.predictor_gain_ = frozen(np.zeros(4) if ratio is None
                                      else _kalman_gain(Phi, Gam, ratio))
        self.jacobian_rank_ = rank
        self.null_space_ = frozen(null)
        self.singular_values_ = frozen(s)
        self.initial_params_ = {k: float(x) for k, x in zip(names, p0)}
        self.nfev_ = int(res.nfev)
        self.cost_ = float(e @ e) / 2
        self.converged_ = bool(res.status > 0)
        self.message_ = str(res.message)
        self.Ts_ = Ts
        self.n_samples_ = N
        self._last = None
        return self

    def _structural_null(self, p: np.ndarray) -> np.ndarray:
        """Structurally unidentifiable directions at p, in the optimiser's coordinates z.

        The output depends on the model parameters only through the transfer
        function (zero-order-hold sampling preserves that), so the null space of
        d(coefficients)/d(parameters) (:func:`structural_identifiability`) is
        also a null space of the Jacobian of the residuals; numerically it shows
        as a singular value at the rounding level of the simulation (about 1e-6
        relative), which no tolerance separates reliably from weakly identified
        directions.
        """
        from ._identifiability import (physical_parameterisation, structural_identifiability,
                                       theta_parameterisation)

        m = len(self._model_names())
        fn = (theta_parameterisation if self.parameterisation == "theta"
              else physical_parameterisation)
        res = structural_identifiability(fn, p[:m], names=self._model_names(),
                                         method="complex-step")
        out = np.zeros((res.null_space_absolute.shape[0], p.size))
        if out.size:
            out[:, :m] = res.null_space_absolute / self._dp_dz(p)[None, :m]
            out /= np.linalg.norm(out, axis=1, keepdims=True)
        return out

    # --- using the fitted model ------------------------------------------------------------
    _fitted_attribute = "model_"

    @property
    def relative_std_(self) -> dict[str, float]:
        """name -> 100 std / |value| (%)."""
        self._check_fitted()
        return {k: (100.0 * self.std_[k] / abs(v) if v != 0 else math.inf)
                for k, v in self.params_.items()}

    def simulate(self, data: Any, *, initial_state: str = "fitted") -> np.ndarray:
        """Simulated motor angle for the input of ``data`` (at its sample time).

        Parameters
        ----------
        data : IODataset
        initial_state : {'fitted', 'zero', 'estimate'}
            'fitted': the fit's x0 (rest at 0 unless estimated); 'zero': rest at
            0; 'estimate': the initial state (all four states) that fits
            ``data.y`` best in least squares (as MATLAB's ``compare``).
        """
        self._check_fitted()
        u, y, Ts = _siso(data, "TwoMassPEM.simulate")
        Phi, Gam = sample_two_mass(self.model_, Ts)
        b, a = _tf(Phi, Gam)
        ys = signal.lfilter(b, a, u)
        if initial_state == "zero":
            return ys
        if initial_state == "fitted":
            return ys + self.x0_[0]
        if initial_state == "estimate":
            F = _free_basis(Phi, u.size)
            x0, *_ = np.linalg.lstsq(F, y - ys, rcond=None)
            return ys + F @ x0
        raise _fail("initial_state", initial_state, "'fitted', 'zero' or 'estimate'")

    def predict(self, data: Any) -> np.ndarray:
        """One-step predictions of the motor angle (the steady-state predictor of the fit;
        for output error, with zero gain, the simulation from the fitted x0)."""
        self._check_fitted()
        u, y, Ts = _siso(data, "TwoMassPEM.predict")
        Phi, Gam = sample_two_mass(self.model_, Ts)
        x0 = float(self.x0_[0])
        if self.noise_ratio_ is None:
            b, a = _tf(Phi, Gam)
            return signal.lfilter(b, a, u) + x0
        K = _kalman_gain(Phi, Gam, self.noise_ratio_)
        return _predict(Phi, Gam, K, u, y - x0) + x0

    def fit_percent(self, data: Any, kind: str = "simulation", *,
                    initial_state: str = "estimate") -> float:
        """Fit (%) ``100 (1 - ||y - yhat|| / ||y - mean(y)||)`` on ``data``.

        Parameters
        ----------
        kind : {'simulation', 'prediction'}
        initial_state : {'estimate', 'fitted', 'zero'}
            For simulation, see :meth:`simulate` (default 'estimate', as
            MATLAB's ``compare``).
        """
        self._check_fitted()
        _, y, _ = _siso(data, "TwoMassPEM.fit_percent")
        if kind == "simulation":
            return fit_percent_value(y, self.simulate(data, initial_state=initial_state))
        if kind == "prediction":
            return fit_percent_value(y, self.predict(data))
        raise _fail("kind", kind, "'simulation' or 'prediction'")

    def score(self, data: Any) -> float:
        """Simulation fit (%) on ``data``: ``fit_percent(data)``.

        ``100 (1 - ||y - y_s|| / ||y - mean(y)||)`` with ``y_s`` the simulated
        motor angle from the initial state that fits ``data.y`` best (MATLAB
        ``compare``'s default, the measure of thesis sec. 4.4); 100 is a
        perfect simulation.
        """
        return self.fit_percent(data)

    def report(self) -> str:
        """The estimates with standard deviations (plain text)."""
        self._check_fitted()
        lines = [f"TwoMassPEM ({self.parameterisation}, {self.method}), {self.n_samples_} samples "
                 f"at Ts = {self.Ts_:g} s, rank {self.jacobian_rank_}/{len(self.param_names_)}"]
        rel = self.relative_std_
        for k in self.param_names_:
            lines.append(f"  {k:>11} = {self.params_[k]: .6g} +- {self.std_[k]:.3g} "
                         f"({rel[k]:.3g} %)")
        lines.append(f"  noise variance {self.noise_variance_:.3g}, {self.nfev_} evaluations")
        return "\n".join(lines)


def _covariance(J: np.ndarray, sigma2: float, structural: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """sigma^2 (J^T J)^-1 on the complement of the structural null space (and of any
    numerically null direction: singular values below 1e-7 of the largest).

    Returns (covariance in z, null directions (rows, orthonormal), singular values of J
    restricted to the complement).
    """
    n = J.shape[1]
    if structural.size:
        q, _ = np.linalg.qr(structural.T, mode="complete")
        k = structural.shape[0]
        comp, null = q[:, k:], q[:, :k].T
    else:
        comp, null = np.eye(n), np.zeros((0, n))
    _, s, vt = np.linalg.svd(J @ comp, full_matrices=False)
    keep = s > _RANK_RTOL * s[0] if s.size and s[0] > 0 else np.zeros(s.size, bool)
    V = comp @ vt.T
    inv = np.where(keep, 1.0 / np.where(keep, s, 1.0) ** 2, 0.0)
    cov = (V * inv) @ V.T * sigma2
    null = np.vstack([null, V[:, ~keep].T]) if np.any(~keep) else null
    return cov, null, s


def _siso(data: Any, owner: str) -> tuple[np.ndarray, np.ndarray, float]:
    from ._arx import _siso as siso

    return siso(data, owner)
