"""IDIM-LS for a rigid joint with friction, and its validation in the known closed loop.

The inverse dynamic identification model (IDIM) of a rigid prismatic or
revolute joint is linear in its parameters,

    tau = M qdd + Fv qd + Fc sign(qd) + offset                      (symmetric)
    tau = M qdd + Fv qd + Fc+ [qd > 0] - Fc- [qd < 0]                (asymmetric)

so the parameters follow from least squares once velocity and acceleration are
known.  Only the position is measured; the standard robotics recipe
(Gautier 1990, Janot et al. 2019) is:

1. zero-phase low-pass filtering of the position, a 4th-order Butterworth
   filter run forward and backward (:func:`scipy.signal.filtfilt`) with its
   cut-off a multiple of the position loop's bandwidth -- 5 times, as in the
   EMPS benchmark's reference scripts (20 Hz bandwidth, 100 Hz cut-off);
2. velocity and acceleration by central differences;
3. parallel filtering and decimation: the torque and *every* column of the
   observation matrix are low-pass filtered and decimated alike
   (:func:`scipy.signal.decimate`, zero phase), which removes the
   high-frequency torque ripple the rigid model cannot explain while keeping
   the equation error consistent;
4. ordinary least squares with standard deviations from
   ``sigma^2 (W^T W)^-1``, relative errors ``100 std / |value|`` and the
   condition number of W.

The two friction forms are the same model while the joint moves
(``Fc = (Fc+ + Fc-)/2``, ``offset = (Fc+ - Fc-)/2``): an offset column and
two one-sided Coulomb columns cannot be estimated together (the columns
``[qd > 0]`` and ``[qd < 0]`` sum to the constant column).  They differ at
standstill only, where the offset keeps acting and the asymmetric Coulomb
force does not; that matters for the closed-loop simulation.

Validation: :func:`simulate_emps` simulates the identified *direct* dynamic
model in the EMPS drive's closed loop, with the controller as it ran (the
position P / velocity P cascade of the benchmark, saturated at +-10 V).

References
----------
M. Gautier, "Numerical calculation of the base inertial parameters of robots",
IEEE ICRA 1990; M. Gautier, "Dynamic identification of robots with power
model", IEEE ICRA 1997 (parallel filtering and decimation).
A. Janot, M. Gautier, M. Brunot, "Data set and reference models of EMPS",
Workshop on Nonlinear System Identification Benchmarks, 2019.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from scipy import io, signal

from .._core.errors import ParameterError
from .._core.validate import _fail, frozen, nonnegative, positive, real
from ._arx import fit_percent_value
from ._base import Estimator

__all__ = ["RigidJointModel", "RigidJointIDIM", "EMPSRecord", "load_emps", "simulate_emps",
           "ClosedLoopSimulation", "simulate_rigid_closed_loop", "BANDWIDTH_MULTIPLE",
           "MAX_CONDITION"]

#: Butterworth cut-off over the position-loop bandwidth (EMPS reference: 5 x 20 Hz).
BANDWIDTH_MULTIPLE = 5.0
#: Largest accepted condition number of the column-equilibrated observation matrix.
MAX_CONDITION = 1e8
#: Default bandwidth when none is given: a position loop sampled 50 times faster.
_DEFAULT_SAMPLES_PER_BANDWIDTH = 50.0
#: Decimated rows required per parameter.
_ROWS_PER_PARAMETER = 10


@dataclass(frozen=True)
class RigidJointModel:
    """Rigid joint with viscous and (possibly asymmetric) Coulomb friction.

    ``force = M qdd + Fv qd + friction(qd) + offset`` with the Coulomb force
    ``+Fc_pos`` while ``qd > 0`` and ``-Fc_neg`` while ``qd < 0``; at standstill
    the Coulomb force sticks anywhere in ``[-Fc_neg, Fc_pos]``.  Units: for a
    prismatic joint kg, N s/m, N (for a revolute one kg m^2, Nm s/rad, Nm).

    Parameters
    ----------
    M : float
        Mass or inertia, > 0.
    Fv : float
        Viscous friction, >= 0.
    Fc_pos, Fc_neg : float
        Coulomb friction in the positive and the negative direction, >= 0.
    offset : float
        Constant force (the symmetric form's offset), any sign.
    """

    M: float
    Fv: float
    Fc_pos: float
    Fc_neg: float
    offset: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "M", positive("RigidJointModel.M", self.M))
        for f in ("Fv", "Fc_pos", "Fc_neg"):
            object.__setattr__(self, f, nonnegative(f"RigidJointModel.{f}", getattr(self, f)))
        object.__setattr__(self, "offset", real("RigidJointModel.offset", self.offset))

    @classmethod
    def symmetric(cls, M: float, Fv: float, Fc: float, offset: float = 0.0) -> RigidJointModel:
        """``M qdd + Fv qd + Fc sign(qd) + offset``."""
        return cls(M, Fv, Fc, Fc, offset)

    @property
    def Fc(self) -> float:
        """Mean Coulomb friction (Fc_pos + Fc_neg) / 2."""
        return 0.5 * (self.Fc_pos + self.Fc_neg)

    def force(self, qd, qdd) -> np.ndarray:
        """Inverse dynamics: the force that moves the joint with ``qd``, ``qdd``
        (sign(0) = 0: no Coulomb force at exactly zero velocity)."""
        qd, qdd = np.asarray(qd, dtype=float), np.asarray(qdd, dtype=float)
        return (self.M * qdd + self.Fv * qd + self.Fc_pos * (qd > 0) - self.Fc_neg * (qd < 0)
                + self.offset)


def _as_force_position(data: Any, owner: str) -> tuple[np.ndarray, np.ndarray, float]:
    from ._arx import _siso

    u, y, Ts = _siso(data, owner)
    return u, y, Ts


class RigidJointIDIM(Estimator):
    """IDIM-LS estimator of :class:`RigidJointModel` from force and position.

    An :class:`~forcekit.identification.Estimator`; :meth:`score` is the
    fit (%) of the model's force to the filtered, decimated force of a data set.

    Parameters
    ----------
    cutoff_hz : float, optional
        Cut-off of the zero-phase Butterworth filter of the position (Hz).
        Default ``BANDWIDTH_MULTIPLE`` (5) times ``bandwidth_hz``.
    decimate : int, optional
        Decimation factor of the parallel filtering.  Default
        ``floor(fs / cutoff_hz)``: the decimation filter (8th-order Chebyshev,
        pass band to 0.8 of the new Nyquist frequency, 0.4 fs / q) then passes
        up to 0.4 times the cut-off, twice the bandwidth.  1: no decimation.
    asymmetric : bool
        Fit Fc+ and Fc- (no offset column) instead of Fc and offset.
    bandwidth_hz : float, optional
        Bandwidth of the position loop (Hz); default fs / 50 (a loop sampled
        fifty times faster than its bandwidth, as the EMPS drive: 1 kHz, about
        20 Hz).  Used only when ``cutoff_hz`` is not given.
    order : int
        Order of the Butterworth filter (4, run forward and backward).

    Attributes
    ----------
    model_ : RigidJointModel
    params_, std_, relative_error_ : dict
        name -> value, standard deviation, ``100 std / |value|`` (%); names
        M, Fv, Fc, offset (symmetric) or M, Fv, Fc_pos, Fc_neg (asymmetric).
    covariance_ : ndarray
        ``sigma^2 (W^T W)^-1``, order ``param_names_``.
    condition_number_ : float
        Of the observation matrix W (raw columns), as reported in the IDIM
        literature; ``equilibrated_condition_number_`` of W with unit columns.
    residual_std_ : float
        Standard deviation of the equation error (force units).
    cutoff_hz_, decimate_ : float, int
        The settings used.
    n_rows_ : int
        Rows of the least-squares problem (after decimation and trimming).
    W_, force_ : ndarray
        The observation matrix and the filtered, decimated force.

    Raises
    ------
    ParameterError
        From :meth:`fit`: NaN samples, too few samples, a cut-off above the
        Nyquist frequency, a rank-deficient observation matrix (the message
        gives its condition number).

    References
    ----------
    Gautier 1990, 1997; Janot, Gautier & Brunot 2019 (EMPS).
    """

    def __init__(self, cutoff_hz: float | None = None, decimate: int | None = None,
                 asymmetric: bool = False, *, bandwidth_hz: float | None = None,
                 order: int = 4) -> None:
        # validated, then stored as given (Estimator)
        if cutoff_hz is not None:
            positive("RigidJointIDIM.cutoff_hz", cutoff_hz)
        if bandwidth_hz is not None:
            positive("RigidJointIDIM.bandwidth_hz", bandwidth_hz)
        if decimate is not None and (isinstance(decimate, bool) or not isinstance(decimate, int)
                                     or decimate < 1):
            raise _fail("RigidJointIDIM.decimate", decimate, "an integer >= 1 or None")
        if not isinstance(asymmetric, bool):
            raise _fail("RigidJointIDIM.asymmetric", asymmetric, "True or False")
        if isinstance(order, bool) or not isinstance(order, int) or not 1 <= order <= 12:
            raise _fail("RigidJointIDIM.order", order, "an integer in 1..12")
        self.cutoff_hz = cutoff_hz
        self.decimate = decimate
        self.asymmetric = asymmetric
        self.bandwidth_hz = bandwidth_hz
        self.order = order

    @property
    def param_names(self) -> tuple[str, ...]:
        return ("M", "Fv", "Fc_pos", "Fc_neg") if self.asymmetric else ("M", "Fv", "Fc", "offset")

    def _settings(self, Ts: float) -> tuple[float, int]:
        fs = 1.0 / Ts
        if self.cutoff_hz is not None:
            fc = float(self.cutoff_hz)
        else:
            bw = float(self.bandwidth_hz) if self.bandwidth_hz is not None \
                else fs / _DEFAULT_SAMPLES_PER_BANDWIDTH
            fc = BANDWIDTH_MULTIPLE * bw
        if fc >= 0.5 * fs:
            raise _fail("RigidJointIDIM: cut-off", fc, f"a frequency below the Nyquist frequency "
                        f"{0.5 * fs:g} Hz of the data")
        q = self.decimate if self.decimate is not None else max(1, int(math.floor(fs / fc)))
        return fc, q

    def observation(self, data: Any) -> tuple[np.ndarray, np.ndarray, dict[str, Any]]:
        """The filtered, decimated observation matrix W and force of ``data``.

        Returns ``(W, force, info)`` with ``info`` holding the cut-off, the
        decimation factor, the trimmed rows and the filtered position,
        velocity and acceleration (undecimated).
        """
        force, pos, Ts = _as_force_position(data, "RigidJointIDIM.fit")
        fc, q = self._settings(Ts)
        n_par = len(self.param_names)
        b, a = signal.butter(self.order, fc / (0.5 / Ts))
        pad = 3 * max(len(a), len(b))
        dec_pad = 3 * 9 if q > 1 else 0            # decimate's Chebyshev I of order 8
        trim = max(1, int(math.ceil(4.0 / (fc * Ts * q))))
        need = max(pad + 3, q * (dec_pad + 1), q * (_ROWS_PER_PARAMETER * n_par + 2 * trim + 2))
        if pos.size < need:
            raise _fail("RigidJointIDIM.fit: data.N", pos.size,
                        f"at least {need} samples (filters, decimation by {q} and "
                        f"{_ROWS_PER_PARAMETER} rows per parameter)")
        qf = signal.filtfilt(b, a, pos)
        qd = np.empty_like(qf)
        qdd = np.empty_like(qf)
        qd[1:-1] = (qf[2:] - qf[:-2]) / (2 * Ts)
        qdd[1:-1] = (qf[2:] - 2 * qf[1:-1] + qf[:-2]) / Ts ** 2
        qd[0], qd[-1], qdd[0], qdd[-1] = qd[1], qd[-2], qdd[1], qdd[-2]
        if self.asymmetric:
            cols = [qdd, qd, (qd > 0).astype(float), -(qd < 0).astype(float)]
        else:
            cols = [qdd, qd, np.sign(qd), np.ones_like(qd)]
        if q > 1:
            # one stacked call: decimate designs its Chebyshev filter and zero-phase set-up
            # once for all the channels (each row is filtered exactly as on its own)
            Z = signal.decimate(np.stack(cols + [force]), q, ftype="iir", zero_phase=True,
                                axis=-1)
            W, y = np.ascontiguousarray(Z[:-1, trim:-trim].T), Z[-1, trim:-trim]
        else:
            W, y = np.column_stack(cols)[trim:-trim], force[trim:-trim]
        info = {"cutoff_hz": fc, "decimate": q, "trim": trim, "position": qf, "velocity": qd,
                "acceleration": qdd}
        return W, y, info

    def fit(self, data: Any) -> RigidJointIDIM:
        """Least-squares fit on ``data`` (IODataset: force -> position); returns self."""
        W, y, info = self.observation(data)
        names = self.param_names
        norms = np.linalg.norm(W, axis=0)
        if np.any(norms == 0):
            zero = [n for n, x in zip(names, norms) if x == 0]
            raise ParameterError(f"RigidJointIDIM.fit: observation matrix has zero column(s) "
                                 f"{zero} (condition number inf): the data do not excite them")
        We = W / norms
        s = np.linalg.svd(We, compute_uv=False)
        cond_e = float(s[0] / s[-1]) if s[-1] > 0 else math.inf
        s_raw = np.linalg.svd(W, compute_uv=False)
        cond = float(s_raw[0] / s_raw[-1]) if s_raw[-1] > 0 else math.inf
        if not cond_e <= MAX_CONDITION:
            raise ParameterError(
                f"RigidJointIDIM.fit: rank-deficient observation matrix: condition number "
                f"{cond:.3g} (column-equilibrated {cond_e:.3g} > {MAX_CONDITION:g}); the "
                "motion does not excite every parameter (e.g. no reversal of the velocity "
                "for Coulomb friction and offset, or no acceleration for M)")
        theta, *_ = np.linalg.lstsq(W, y, rcond=None)
        r = y - W @ theta
        dof = y.size - theta.size
        sigma2 = float(r @ r) / dof
        inv = np.linalg.inv(We.T @ We) / np.outer(norms, norms)
        cov = sigma2 * inv
        std = np.sqrt(np.clip(np.diag(cov), 0.0, None))
        self.params_ = {n: float(v) for n, v in zip(names, theta)}
        self.std_ = {n: float(v) for n, v in zip(names, std)}
        self.relative_error_ = {n: (100.0 * sd / abs(v) if v != 0 else math.inf)
                                for n, v, sd in zip(names, theta, std)}
        self.covariance_ = frozen(cov)
        self.param_names_ = names
        self.condition_number_ = cond
        self.equilibrated_condition_number_ = cond_e
        self.residual_std_ = math.sqrt(sigma2)
        self.cutoff_hz_ = float(info["cutoff_hz"])
        self.decimate_ = int(info["decimate"])
        self.n_rows_ = int(y.size)
        self.W_ = frozen(W)
        self.force_ = frozen(y)
        p = self.params_
        if self.asymmetric:
            self.model_ = _model(p["M"], p["Fv"], p["Fc_pos"], p["Fc_neg"], 0.0)
        else:
            self.model_ = _model(p["M"], p["Fv"], p["Fc"], p["Fc"], p["offset"])
        return self

    _fitted_attribute = "model_"

    def force_fit_percent(self) -> float:
        """Fit (%) of the model's force to the filtered, decimated force of the fit."""
        self._check_fitted()
        return fit_percent_value(self.force_, self.W_ @ np.array(list(self.params_.values())))

    def score(self, data: Any) -> float:
        """Force fit (%) on ``data``: the model's force ``W theta`` against the force.

        ``100 (1 - ||f - W theta|| / ||f - mean(f)||)`` with ``W`` and ``f`` the
        observation matrix and force of ``data`` (:meth:`observation`: filtered,
        differentiated, decimated with this estimator's settings), the equation
        error IDIM-LS minimises; on the data of the fit it equals
        :meth:`force_fit_percent`.  100 is a perfect reconstruction.

        References
        ----------
        Gautier 1997 (parallel filtering and decimation of W and the force).
        """
        self._check_fitted()
        W, force, _ = self.observation(data)
        return fit_percent_value(force, W @ np.array([self.params_[n] for n in self.param_names_]))

    def report(self) -> str:
        """Estimates with standard deviations and relative errors (plain text)."""
        self._check_fitted()
        lines = [f"IDIM-LS ({'asymmetric' if self.asymmetric else 'symmetric'} Coulomb), "
                 f"cut-off {self.cutoff_hz_:g} Hz, decimation {self.decimate_}, "
                 f"{self.n_rows_} rows, cond(W) = {self.condition_number_:.3g}"]
        for n in self.param_names_:
            lines.append(f"  {n:>7} = {self.params_[n]: .5g} +- {self.std_[n]:.3g} "
                         f"({self.relative_error_[n]:.3g} %)")
        lines.append(f"  residual std {self.residual_std_:.3g}")
        return "\n".join(lines)


def _model(M: float, Fv: float, Fc_pos: float, Fc_neg: float, offset: float) -> RigidJointModel:
    bad = {k: v for k, v in (("M", M), ("Fv", Fv), ("Fc_pos", Fc_pos), ("Fc_neg", Fc_neg))
           if (v <= 0 if k == "M" else v < 0)}
    if bad:
        raise ParameterError(f"RigidJointIDIM.fit: estimates {bad} are not physical (M > 0, "
                             "frictions >= 0): the data or the settings do not suit the model")
    return RigidJointModel(M, Fv, Fc_pos, Fc_neg, offset)


# --- the EMPS records ----------------------------------------------------------------------

@dataclass(frozen=True, eq=False)
class EMPSRecord:
    """One EMPS experiment (Janot et al. 2019), as stored in the benchmark's .mat files.

    Attributes
    ----------
    t, qm, qg, vir : ndarray
        Time (s), motor position (m), reference position (m), drive input (V).
    gtau, kp, kv : float
        Drive gain (N/V), position gain (1/s), velocity gain (V/(m/s)).
    pulses : ndarray or None
        The pulses of DATA_EMPS_PULSES.mat (``pulses_N``).  In the stored data
        they are part of ``vir``: ``vir`` equals the cascade's output plus
        ``pulses_N`` (see :func:`simulate_emps`).
    name : str
    """

    t: np.ndarray
    qm: np.ndarray
    qg: np.ndarray
    vir: np.ndarray
    gtau: float
    kp: float
    kv: float
    pulses: np.ndarray | None = None
    name: str = ""

    @property
    def Ts(self) -> float:
        """Mean sample time (s)."""
        return float((self.t[-1] - self.t[0]) / (self.t.size - 1))

    @property
    def force(self) -> np.ndarray:
        """Motor force gtau * vir (N)."""
        return self.gtau * self.vir

    def controller_output(self) -> np.ndarray:
        """The P/P cascade's output on the measured positions:
        ``kv (kp (qg - qm) - v)`` with ``v[k] = (qm[k] - qm[k-2]) / (2 Ts)`` (V)."""
        Ts = self.Ts
        q = self.qm
        v = np.zeros_like(q)
        v[2:] = (q[2:] - q[:-2]) / (2 * Ts)
        v[1] = (q[1] - q[0]) / (2 * Ts)
        return self.kv * (self.kp * (self.qg - q) - v)

    def dataset(self):
        """Force (N) -> motor position (m) as an :class:`IODataset` at :attr:`Ts`."""
        from ._data import IODataset

        return IODataset(self.force, self.qm, self.Ts, input_names=("force",),
                         output_names=("qm",), input_units=("N",), output_units=("m",),
                         name=self.name)


def load_emps(path: str | Path) -> EMPSRecord:
    """Read DATA_EMPS.mat or DATA_EMPS_PULSES.mat (MATLAB v5, :func:`scipy.io.loadmat`).

    Raises
    ------
    ParameterError
        A missing file or variable (the message lists the variables present).
    """
    path = Path(path)
    try:
        d = io.loadmat(path)
    except (OSError, ValueError) as exc:
        raise ParameterError(f"load_emps: cannot read {path}: {exc}") from None
    need = ("t", "qm", "qg", "vir", "gtau", "kp", "kv")
    missing = [k for k in need if k not in d]
    if missing:
        present = sorted(k for k in d if not k.startswith("__"))
        raise ParameterError(f"load_emps: {path.name} lacks {missing}: it has {present}")
    col = lambda k: frozen(np.asarray(d[k], dtype=float).ravel())  # noqa: E731
    pulses = col("pulses_N") if "pulses_N" in d else None
    return EMPSRecord(t=col("t"), qm=col("qm"), qg=col("qg"), vir=col("vir"),
                      gtau=float(np.asarray(d["gtau"]).ravel()[0]),
                      kp=float(np.asarray(d["kp"]).ravel()[0]),
                      kv=float(np.asarray(d["kv"]).ravel()[0]), pulses=pulses, name=path.stem)


# --- the closed loop ----------------------------------------------------------------------------

@dataclass(frozen=True, eq=False)
class ClosedLoopSimulation:
    """A simulated closed-loop run: positions, velocities, drive inputs and forces per sample."""

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    vir: np.ndarray
    force: np.ndarray

    def fit_percent(self, measured) -> float:
        """NRMSE fit (%) of the simulated position to ``measured``."""
        return fit_percent_value(measured, self.q)

    def max_error(self, measured) -> float:
        """Largest |q - measured|."""
        return float(np.max(np.abs(self.q - np.asarray(measured, dtype=float))))

    def rms_error(self, measured) -> float:
        return float(np.sqrt(np.mean((self.q - np.asarray(measured, dtype=float)) ** 2)))


def _phis(a: float, t: float) -> tuple[float, float, float]:
    """exp(-a t), (1 - exp(-a t))/a and (t - phi1)/a, with their a -> 0 limits."""
    x = a * t
    if x < 1e-6:
        return 1.0 - x + 0.5 * x * x, t * (1.0 - 0.5 * x + x * x / 6.0), \
            t * t * (0.5 - x / 6.0 + x * x / 24.0)
    e = math.exp(-x)
    p1 = -math.expm1(-x) / a
    return e, p1, (t - p1) / a


def _advance(q: float, v: float, F: float, h: float, M: float, Fv: float, Fcp: float,
             Fcn: float) -> tuple[float, float]:
    """Exact solution over h of M v' = F - Fv v - Coulomb(v) with stick at v = 0.

    F is the constant net force without friction (drive force minus offset).
    """
    a = Fv / M
    remaining = h
    for _ in range(3):
        if v == 0.0:
            if F > Fcp:
                s = 1.0
            elif F < -Fcn:
                s = -1.0
            else:
                return q, 0.0                      # sticks for the rest of the interval
        else:
            s = 1.0 if v > 0 else -1.0
        f = (F - (Fcp if s > 0 else -Fcn)) / M     # v' = f - a v while moving with sign s
        e, p1, p2 = _phis(a, remaining)
        v_end = v * e + f * p1
        if v_end * s > 0:
            return q + v * p1 + f * p2, v_end
        # the velocity reaches zero at t* within the interval
        if a > 0:
            v_inf = f / a
            ratio = (v - v_inf) / (-v_inf) if v_inf != 0 else math.inf
            t_star = math.log(ratio) / a if ratio > 1 else remaining
        else:
            t_star = -v / f if f != 0 else remaining
        t_star = min(max(t_star, 0.0), remaining)
        e, p1, p2 = _phis(a, t_star)
        q = q + v * p1 + f * p2
        v = 0.0
        remaining -= t_star
        if remaining <= 0:
            return q, 0.0
    return q, v


def simulate_rigid_closed_loop(model: RigidJointModel, qg, Ts: float, *, kp: float, kv: float,
                               gtau: float, pulses=None, v_limit: float = 10.0, q0: float = 0.0,
                               load_force=None) -> ClosedLoopSimulation:
    """The rigid joint in the EMPS drive's sampled position P / velocity P cascade.

    At each sample k the controller reads the position q[k] and sets

        vir[k] = clip(kv (kp (qg[k] - q[k]) - v[k]), -v_limit, v_limit) + pulses[k],
        v[k]   = (qf[k] - qf[k-1]) / Ts,  qf[k] = (q[k] + q[k-1]) / 2,

    (the two-tap filtered difference, ``v[k] = (q[k] - q[k-2]) / (2 Ts)``); the
    drive force ``gtau vir[k]`` (plus ``load_force[k]``) holds until the next
    sample.  Between samples the model is integrated exactly: viscous plus
    Coulomb friction under a constant force has a closed-form solution, and
    when the velocity reaches zero the joint sticks while the force stays
    within the static band ``offset + [-Fc_neg, Fc_pos]`` (else it breaks
    away in the direction of the force).  No regularised sign, no step size.

    Parameters
    ----------
    model : RigidJointModel
    qg : array_like (N,)
        Reference positions at the samples.
    Ts : float
        Sample time (s).
    kp, kv, gtau : float
        Controller gains and drive gain of the benchmark.
    pulses : array_like (N,), optional
        Added to the controller output (V) after the saturation, as in the
        pulses experiment.
    v_limit : float
        Saturation of the controller output (V); the benchmark's 10 V.
    q0 : float
        Initial position (at rest).
    load_force : array_like (N,), optional
        An external force (N) on the load, positive in the direction of q.

    Returns
    -------
    ClosedLoopSimulation

    References
    ----------
    Janot, Gautier & Brunot 2019 (the EMPS drive and its controller).
    """
    if not isinstance(model, RigidJointModel):
        raise _fail("model", model, "a RigidJointModel")
    qg = np.asarray(qg, dtype=float).ravel()
    N = qg.size
    Ts = positive("Ts", Ts)
    extra = np.zeros(N) if pulses is None else np.asarray(pulses, dtype=float).ravel()
    load = np.zeros(N) if load_force is None else np.asarray(load_force, dtype=float).ravel()
    if extra.size != N or load.size != N:
        raise _fail("pulses/load_force", (extra.size, load.size), f"{N} samples like qg")
    if not (np.all(np.isfinite(qg)) and np.all(np.isfinite(extra)) and np.all(np.isfinite(load))):
        raise ParameterError("simulate_rigid_closed_loop: non-finite samples in qg, pulses or "
                             "load_force")
    M, Fv, Fcp, Fcn, off = model.M, model.Fv, model.Fc_pos, model.Fc_neg, model.offset
    q_out = np.empty(N)
    v_out = np.empty(N)
    vir_out = np.empty(N)
    q, v = float(q0), 0.0
    q1 = q2 = float(q0)                          # q[k-1], q[k-2]
    gref, ex, ld = qg.tolist(), extra.tolist(), load.tolist()
    for k in range(N):
        q_out[k], v_out[k] = q, v
        vel = (q - q2) / (2 * Ts)
        u = kv * (kp * (gref[k] - q) - vel)
        u = min(max(u, -v_limit), v_limit) + ex[k]
        vir_out[k] = u
        q2, q1 = q1, q
        q, v = _advance(q, v, gtau * u + ld[k] - off, Ts, M, Fv, Fcp, Fcn)
    return ClosedLoopSimulation(t=frozen(np.arange(N) * Ts), q=frozen(q_out), qd=frozen(v_out),
                                vir=frozen(vir_out), force=frozen(gtau * vir_out))


def simulate_emps(model: RigidJointModel, record: EMPSRecord, *, v_limit: float = 10.0
                  ) -> ClosedLoopSimulation:
    """Simulate ``model`` in the closed loop of ``record`` (its reference, gains and pulses).

    The pulses of DATA_EMPS_PULSES.mat are added to the controller output: in
    the stored data ``vir`` equals the cascade's output on the measured
    positions plus ``pulses_N`` (to about 1 %), so the pulses reach the load as
    ``gtau pulses_N`` newtons.
    """
    return simulate_rigid_closed_loop(model, record.qg, record.Ts, kp=record.kp, kv=record.kv,
                                      gtau=record.gtau, pulses=record.pulses, v_limit=v_limit,
                                      q0=float(record.qm[0]))
