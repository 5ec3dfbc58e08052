"""Initial values for the grey-box fit, read off simple experiments (thesis sec. 4.2-4.4).

The thesis chose ``K, T, zz, wz, zp, wp`` of the transfer function (4.4) from a
velocity step response and the Bode plot of an ARMAX model, then solved the
coefficient matching (4.6) for the seven thetas.  This module does the same
without a person reading plots:

* :func:`step_response_parameters` -- the velocity gain ``K T wz^2 / wp^2`` and
  the dominating time constant ``T`` from a torque step with the motor velocity
  as output (Fig 4.2), by a least-squares fit of a first-order step response;
* :func:`estimate_frequency_response` -- an empirical frequency response of
  torque to motor angle from broadband data (Welch H1 estimate of the
  differenced output, which removes the integrator);
* :func:`resonance_parameters` -- ``wz, zz, wp, zp`` from the valley
  (antiresonance) and the peak (resonance) of that magnitude, with damping from
  the half-power bandwidth;
* :func:`solve_coefficient_equations` -- the solution of (4.6) (with the
  consistency relation as the seventh equation) and
  :func:`coefficient_equations_residual` to check any theta against (4.6);
* :func:`initial_model` -- all of it in one call.

References
----------
Henriksson 2000, sec. 4.2 (experiments, Fig 4.2-4.3), eqs. (4.4), (4.6).
P. D. Welch, "The use of fast Fourier transform for the estimation of power
spectra", IEEE Trans. Audio Electroacoust. 15(2), 1967 (H1 = Puy / Puu).
D. J. Ewins, *Modal Testing*, 2nd ed., 2000, sec. 4.3 (half-power bandwidth).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import signal

from .._core.errors import ParameterError
from .._core.validate import _fail, frozen, positive
from ..models import TransferParameters, TwoMassJoint
from ._arx import _siso

__all__ = ["StepResponseEstimate", "FrequencyResponseEstimate", "ResonanceEstimate",
           "step_response_parameters", "estimate_frequency_response", "resonance_parameters",
           "low_frequency_parameters", "transfer_parameters_from_experiments",
           "solve_coefficient_equations", "coefficient_equations_residual", "initial_model"]


# --- step response ---------------------------------------------------------------

@dataclass(frozen=True)
class StepResponseEstimate:
    """First-order reading of a velocity step response.

    Attributes
    ----------
    gain : float
        Stationary velocity per input step (rad/s per Nm); for the two-mass
        joint ``K T wz^2 / wp^2`` (Henriksson 2000, sec. 4.2).
    T : float
        Dominating time constant (s).
    amplitude : float
        Size of the input step (Nm).
    step_time : float
        Time of the step (s from the start of the record).
    initial : float
        Output level before the step (rad/s).
    fit_percent : float
        NRMSE fit (%) of the first-order response to the data.
    """

    gain: float
    T: float
    amplitude: float
    step_time: float
    initial: float
    fit_percent: float


def step_response_parameters(data: Any) -> StepResponseEstimate:
    """Velocity gain and dominating time constant from a torque step (thesis Fig 4.2).

    The step is where ``|u[k+1] - u[k]|`` is largest; its size is the change of
    the input's median level.  An input that is constant over the whole record
    is a step at its start from rest at zero.  For the first-order reading

        y(t) = y0 + g A (1 - exp(-(t - t0)/T)),  t >= t0   (y0 before)

    the gain ``g`` is the mean of the last quarter of the record over the step
    (y0 the mean before it) and T the area method's time constant,
    ``T = int (1 - (y - y0) / (g A)) dt`` (trapezoidal rule from the step over
    eight time constants: the rest of the record only adds the error of the
    final level): for any stable response the area
    is the sum of its time constants, ``-G'(0)/G(0)``, which for the joint's
    velocity is ``T + 2 zp/wp - 2 zz/wz`` -- T to 0.4 % for (4.7), while a
    least-squares fit of the exponential is pulled by the oscillation of the
    lightly damped pair.  Noise integrates to little in either.

    Parameters
    ----------
    data : IODataset
        Input torque (one step), output motor velocity.

    Returns
    -------
    StepResponseEstimate

    Raises
    ------
    ParameterError
        No step in the input, no response, or a response that has not settled
        within the record (the area time constant exceeds a quarter of it).

    References
    ----------
    Henriksson 2000, sec. 4.2 and Fig 4.2; K. J. Åström, T. Hägglund, *PID
    Controllers: Theory, Design, and Tuning*, 2nd ed., 1995, sec. 2.7 (area
    method).
    """
    u, y, Ts = _siso(data, "step_response_parameters")
    N = u.size
    if N < 20:
        raise _fail("step_response_parameters: data.N", N, "at least 20 samples")
    du = np.diff(u)
    k = int(np.argmax(np.abs(du)))
    scale = max(float(np.abs(u).max()), 1e-300)
    if abs(du[k]) <= 1e-9 * scale:
        # no jump inside the record: the step is at its start, from rest at 0
        s0, A, y0 = 0, float(np.median(u)), float(y[0])
        if A == 0:
            raise ParameterError("step_response_parameters: the input has no step (u = 0)")
    else:
        s0 = k + 1                               # first sample with the new input level
        A = float(np.median(u[s0:]) - np.median(u[:s0]))
        y0 = float(np.mean(y[:s0]))
        if A == 0:
            raise ParameterError("step_response_parameters: the input has no step")
    t = np.arange(N) * Ts
    t0 = s0 * Ts
    tail = y[N - max(N // 4, 1):]
    g0 = (float(np.mean(tail)) - y0) / A
    if g0 == 0:
        raise ParameterError("step_response_parameters: the output does not respond to the step")
    # dominating time constant by the area method: the area between the final level
    # and the response, over the size of the response, is the sum of the time
    # constants (-G'(0)/G(0)); the lightly damped pole and zero pairs add only
    # 2 zp/wp - 2 zz/wz (0.5 ms for (4.7)), and noise integrates to little
    rise = (y[s0:] - y0) / (g0 * A)
    T = float(np.trapezoid(1.0 - rise, dx=Ts)) if rise.size > 1 else math.nan
    for _ in range(2):
        # integrate over 8 T only: beyond it the error of the final level would add up
        if math.isfinite(T) and T > 0:
            n = min(rise.size, max(int(math.ceil(8 * T / Ts)) + 1, 2))
            T = float(np.trapezoid(1.0 - rise[:n], dx=Ts))
    settled = np.abs(np.mean(rise[rise.size // 2:rise.size * 3 // 4]) - 1.0)
    if not (math.isfinite(T) and T > 0) or T > 0.25 * (N - s0) * Ts or settled > 0.05:
        raise ParameterError(f"step_response_parameters: the response has not settled within "
                             f"the record (area time constant {T:.3g} s over "
                             f"{(N - s0) * Ts:.3g} s after the step): record at least five "
                             "time constants")
    g = g0
    tt = t[s0:] - t0
    model = np.full(N, y0)
    model[s0:] = y0 + g * A * -np.expm1(-tt / T)
    fit = 100.0 * (1.0 - np.linalg.norm(model - y) / max(np.linalg.norm(y - y.mean()), 1e-300))
    return StepResponseEstimate(gain=float(g), T=float(T), amplitude=A, step_time=t0,
                                initial=float(y0), fit_percent=float(fit))


# --- frequency response -------------------------------------------------------------

@dataclass(frozen=True, eq=False)
class FrequencyResponseEstimate:
    """An empirical frequency response.

    Attributes
    ----------
    w : ndarray
        Frequencies (rad/s), ascending, > 0.
    H : ndarray (complex)
        Response (output units per input unit) at ``w``.
    coherence : ndarray
        Magnitude-squared coherence of input and (differenced) output, 0..1.
    Ts : float
        Sample time of the data (s).
    nperseg : int
        Welch segment length (samples).
    """

    w: np.ndarray
    H: np.ndarray
    coherence: np.ndarray
    Ts: float
    nperseg: int

    @property
    def magnitude(self) -> np.ndarray:
        return np.abs(self.H)


def estimate_frequency_response(data: Any, *, nperseg: int | None = None,
                                integrating: bool = True) -> FrequencyResponseEstimate:
    """Welch H1 estimate of the frequency response from broadband data.

    ``H = P_u,dy / P_u,u / (1 - exp(-j w Ts))`` with ``dy[k] = y[k] - y[k-1]``:
    differencing makes the output of an integrating plant stationary (the
    motor angle drifts under a PRBS), and dividing by the difference operator
    restores the angle's response.  Hann windows, 50 % overlap, segments
    detrended (constant).

    Parameters
    ----------
    data : IODataset
        Input torque, output motor angle (one channel each).
    nperseg : int, optional
        Segment length; default the largest power of two <= N/4 (at least 64):
        about seven averaged segments, resolution ``2 pi / (nperseg Ts)``.
    integrating : bool
        Difference the output first (default True); False estimates the
        response of y directly.

    Returns
    -------
    FrequencyResponseEstimate
        Without the zero frequency.

    References
    ----------
    Welch 1967; J. S. Bendat, A. G. Piersol, *Random Data*, 4th ed., 2010,
    sec. 9.2 (H1 estimator, coherence).
    """
    u, y, Ts = _siso(data, "estimate_frequency_response")
    N = u.size
    if nperseg is None:
        nperseg = max(64, 2 ** int(math.floor(math.log2(max(N // 4, 2)))))
    if isinstance(nperseg, bool) or not isinstance(nperseg, (int, np.integer)) or nperseg < 8:
        raise _fail("nperseg", nperseg, "an integer >= 8")
    nperseg = int(nperseg)
    if N < 2 * nperseg:
        raise _fail("estimate_frequency_response: data.N", N,
                    f"at least 2 nperseg = {2 * nperseg} samples")
    if integrating:
        yy, uu = np.diff(y), u[1:]
    else:
        yy, uu = y, u
    fs = 1.0 / Ts
    f, Puu = signal.welch(uu, fs=fs, nperseg=nperseg)
    _, Puy = signal.csd(uu, yy, fs=fs, nperseg=nperseg)
    _, Pyy = signal.welch(yy, fs=fs, nperseg=nperseg)
    ok = (f > 0) & (Puu > 1e-14 * Puu.max())
    w = 2 * math.pi * f[ok]
    H = Puy[ok] / Puu[ok]
    coh = np.abs(Puy[ok]) ** 2 / np.maximum(Puu[ok] * Pyy[ok], 1e-300)
    if integrating:
        H = H / (1.0 - np.exp(-1j * w * Ts))
    return FrequencyResponseEstimate(w=frozen(w), H=frozen(H), coherence=frozen(np.clip(coh, 0, 1)),
                                     Ts=Ts, nperseg=nperseg)


@dataclass(frozen=True)
class ResonanceEstimate:
    """Antiresonance (zeros) and resonance (poles) read off a magnitude response.

    ``wz, wp`` in rad/s, damping ratios ``zz, zp`` from the half-power
    bandwidth; ``peak_db``/``valley_db`` are the heights of peak and valley over
    the low-frequency level of the compensated magnitude (dB).
    """

    wz: float
    zz: float
    wp: float
    zp: float
    peak_db: float
    valley_db: float


def _crossing(w: np.ndarray, m: np.ndarray, i: int, level: float, step: int) -> float:
    """Frequency where m crosses ``level`` walking from index i by ``step`` (linear interp.)."""
    j = i
    above = m[i] > level
    while 0 <= j + step < m.size:
        if (m[j + step] > level) != above:
            a, b = m[j], m[j + step]
            return float(w[j] + (level - a) / (b - a) * (w[j + step] - w[j]))
        j += step
    return math.nan


def _refine(w: np.ndarray, lm: np.ndarray, i: int) -> float:
    """Vertex of the parabola through (w, log m) at i-1, i, i+1."""
    if i <= 0 or i >= w.size - 1:
        return float(w[i])
    x, yv = w[i - 1:i + 2], lm[i - 1:i + 2]
    c = np.polyfit(x - x[1], yv, 2)
    if c[0] == 0:
        return float(w[i])
    v = -c[1] / (2 * c[0])
    return float(x[1] + np.clip(v, x[0] - x[1], x[2] - x[1]))


def _pair(w: np.ndarray, wn: float, z: float) -> np.ndarray:
    """|1 + 2 z j w / wn - (w / wn)^2|: a normalised second-order factor."""
    return np.abs(1.0 - (w / wn) ** 2 + 2j * z * w / wn)


def resonance_parameters(response: Any, H: Any = None, *, T: float | None = None,
                         band: tuple[float, float] | None = None,
                         iterations: int = 3, min_coherence: float = 0.5) -> ResonanceEstimate:
    """wz, zz, wp, zp from the antiresonance valley and the resonance peak.

    The magnitude is compensated for the rigid-body part, ``m(w) = |G(jw)| w
    |jw + 1/T|`` (``w^2`` when T is not given), which leaves
    ``K |zeros(jw)| / |poles(jw)|``: flat at low frequency, a valley at wz and
    a peak at wp.  Peak and valley are located on the grid and refined by a
    parabola through log m; the damping ratio is half the relative half-power
    bandwidth, ``z = (w2 - w1) / (2 wn)``, where m falls to peak/sqrt(2) (rises
    to valley*sqrt(2)).  Each pair's half-power points are read after dividing
    out the other pair's factor (``iterations`` passes), since zero and pole
    lie close (92 and 141 rad/s for (4.7)).

    Parameters
    ----------
    response : FrequencyResponseEstimate or array_like
        The response, or the frequencies w (rad/s) with ``H`` given.
    H : array_like, optional
        Complex response (or magnitudes) at w.
    T : float, optional
        Time constant of the real pole (s), e.g. from the step response.
    band : (float, float), optional
        Search band (rad/s); default from 4/T (or the 5th frequency) to
        0.9 times the highest frequency.
    iterations : int
        Passes of the half-power reading with the other pair divided out.
    min_coherence : float
        Peak and valley are searched only where the coherence of a
        :class:`FrequencyResponseEstimate` is at least this (default 0.5): the
        compensated magnitude grows with frequency, and where the input has
        no power (a PRBS's spectral zeros) the estimate is noise.

    Returns
    -------
    ResonanceEstimate

    Raises
    ------
    ParameterError
        If no valley below a peak is found in the band.

    References
    ----------
    Henriksson 2000, Fig 4.4 / 4.6 (wz ~ 92, wp ~ 141 rad/s read off Bode
    plots); Ewins 2000, sec. 4.3 (half-power bandwidth).
    """
    coh = None
    if isinstance(response, FrequencyResponseEstimate):
        w, Hm = np.asarray(response.w, float), np.abs(np.asarray(response.H))
        coh = np.asarray(response.coherence, float)
    else:
        if H is None:
            raise ParameterError("resonance_parameters: give a FrequencyResponseEstimate or (w, H)")
        w, Hm = np.asarray(response, float).ravel(), np.abs(np.asarray(H)).ravel()
    if w.size != Hm.size or w.size < 8 or not np.all(np.isfinite(w)) or not np.all(np.isfinite(Hm)):
        raise _fail("resonance_parameters: response", f"<{w.size} frequencies>",
                    "at least 8 finite frequencies with finite responses")
    order = np.argsort(w)
    w, Hm = w[order], Hm[order]
    good = np.ones(w.size, bool) if coh is None else coh[order] >= min_coherence
    comp = w * (np.abs(1j * w + 1.0 / T) if T is not None and math.isfinite(T) else w)
    m = Hm * comp
    lo, hi = band if band is not None else (4.0 / T if T else w[min(4, w.size - 1)], 0.9 * w[-1])
    sel = np.flatnonzero((w >= lo) & (w <= hi))
    if sel.size < 5:
        raise _fail("resonance_parameters: band", (lo, hi), "a band with at least 5 frequencies")
    ws, ms, ok = w[sel], m[sel], good[sel]
    if np.count_nonzero(ok) < 5:
        raise ParameterError(f"resonance_parameters: fewer than 5 frequencies with coherence >= "
                             f"{min_coherence:g} in {lo:.4g}..{hi:.4g} rad/s")
    ip = int(np.argmax(np.where(ok, ms, -np.inf)))
    if ip == 0:
        raise ParameterError("resonance_parameters: no resonance peak inside the band "
                             f"{lo:.4g}..{hi:.4g} rad/s")
    iz = int(np.argmin(np.where(ok[:ip], ms[:ip], np.inf)))
    if iz == 0 and ms[0] <= ms[1:ip + 1].min():
        raise ParameterError("resonance_parameters: no antiresonance valley below the peak at "
                             f"{ws[ip]:.4g} rad/s")
    lms = np.log(ms)
    wp, wz = _refine(ws, lms, ip), _refine(ws, lms, iz)
    zp = zz = 0.05
    low = (w >= lo) & (w <= 0.5 * wz)
    level = float(np.median(m[low])) if np.any(low) else float(ms[0])
    # |wn^2 - w^2 + 2 j z wn w| is extreme at w = wn sqrt(1 - 2 z^2), not at wn
    natural = lambda w_ext, z: w_ext / math.sqrt(max(1.0 - 2.0 * z * z, 1e-6))  # noqa: E731
    for _ in range(max(1, int(iterations))):
        mp = ms / _pair(ws, wz, zz)              # the zeros divided out: the pole pair's peak
        jp = int(np.argmax(np.where(ok, mp, -np.inf)))
        w_ext = _refine(ws, np.log(mp), jp)
        a = _crossing(ws, mp, jp, mp[jp] / math.sqrt(2), -1)
        b = _crossing(ws, mp, jp, mp[jp] / math.sqrt(2), +1)
        if math.isfinite(a) and math.isfinite(b):
            zp = (b - a) / (2 * w_ext)
        wp = natural(w_ext, zp)
        mz = ms * _pair(ws, wp, zp)              # the poles divided out: the zero pair's valley
        jz = int(np.argmin(np.where(ok[:max(jp, 2)], mz[:max(jp, 2)], np.inf)))
        w_ext = _refine(ws, np.log(mz), jz)
        a = _crossing(ws, mz, jz, mz[jz] * math.sqrt(2), -1)
        b = _crossing(ws, mz, jz, mz[jz] * math.sqrt(2), +1)
        if math.isfinite(a) and math.isfinite(b):
            zz = (b - a) / (2 * w_ext)
        wz = natural(w_ext, zz)
    return ResonanceEstimate(wz=wz, zz=float(zz), wp=wp, zp=float(zp),
                             peak_db=float(20 * math.log10(ms[ip] / level)),
                             valley_db=float(20 * math.log10(ms[iz] / level)))


def low_frequency_parameters(response: FrequencyResponseEstimate, wz: float,
                             *, upper: float | None = None) -> tuple[float, float]:
    """(velocity gain, T) from the low-frequency part of a frequency response.

    Below the resonances ``G(jw) ~ g / (jw (1 + jw T))`` with ``g = K T wz^2 /
    wp^2``, so ``1 / (jw G) = (1 + jw T) / g``: real part ``1/g``, imaginary
    part ``w T / g`` -- linear least squares over the frequencies below
    ``upper`` (default wz / 3), weighted by the coherence.  Used when no step
    response is available.
    """
    w, H = np.asarray(response.w), np.asarray(response.H)
    upper = wz / 3.0 if upper is None else positive("upper", upper)
    sel = (w > 0) & (w <= upper)
    if np.count_nonzero(sel) < 3:
        raise ParameterError(f"low_frequency_parameters: fewer than 3 frequencies below "
                             f"{upper:.4g} rad/s (resolution {w[0]:.4g} rad/s): use a step "
                             "response or longer segments")
    r = 1.0 / (1j * w[sel] * H[sel])
    c = np.sqrt(np.asarray(response.coherence)[sel])
    # r = a + j w b with a = 1/g, b = T/g
    M = np.concatenate([np.c_[c, 0 * c], np.c_[0 * c, c * w[sel]]])
    rhs = np.concatenate([c * r.real, c * r.imag])
    (a, b), *_ = np.linalg.lstsq(M, rhs, rcond=None)
    if a <= 0 or b <= 0:
        raise ParameterError(f"low_frequency_parameters: no first-order low-frequency behaviour "
                             f"(1/g = {a:.3g}, T/g = {b:.3g})")
    return 1.0 / a, b / a


# --- (4.6) ---------------------------------------------------------------------------

def transfer_parameters_from_experiments(gain: float, T: float,
                                         resonance: ResonanceEstimate) -> TransferParameters:
    """K, T, zz, wz, zp, wp from the velocity gain, T and the resonances.

    ``K = gain wp^2 / (T wz^2)`` (the velocity gain is ``K T wz^2 / wp^2``,
    Henriksson 2000, sec. 4.2).
    """
    gain, T = positive("gain", gain), positive("T", T)
    K = gain * resonance.wp ** 2 / (T * resonance.wz ** 2)
    return TransferParameters(K=K, T=T, zz=resonance.zz, wz=resonance.wz, zp=resonance.zp,
                              wp=resonance.wp)


def coefficient_equations_residual(theta: Any, tp: TransferParameters) -> np.ndarray:
    """Relative residuals of the six equations (4.6) for th1..th7 and (K, T, zz, wz, zp, wp).

    Each residual is (left - right) / |right| (absolute where the right side is 0).

    References
    ----------
    Henriksson 2000, eq. (4.6).
    """
    t1, t2, t3, t4, t5, t6, t7 = (float(x) for x in (theta.theta if hasattr(theta, "theta")
                                                      else theta))
    iT = 1.0 / tp.T
    pairs = [
        (t4, tp.K),
        (t6 - t5, 2 * tp.zz * tp.wz),
        (t7, tp.wz ** 2),
        (-t2 - t3 - t5 + t6, 2 * tp.zp * tp.wp + iT),
        (-t1 + t2 * t5 - t3 * t6 + t7 + t3 * t5, tp.wp ** 2 + 2 * tp.zp * tp.wp * iT),
        (-t3 * t7 + t1 * t5, tp.wp ** 2 * iT),
    ]
    return np.array([(lhs - rhs) / (abs(rhs) if rhs != 0 else 1.0) for lhs, rhs in pairs])


def solve_coefficient_equations(tp: TransferParameters, *, name: str = "",
                                rtol: float = 1e-8) -> TwoMassJoint:
    """Solve (4.6) for th1..th7, with th6 th1 = th7 th2 (consistency) as the seventh equation.

    Delegates to :meth:`TwoMassJoint.from_transfer_parameters` (closed form) and
    checks the result against (4.6).

    Raises
    ------
    ParameterError
        If no two-mass joint has these transfer parameters, or the residual of
        (4.6) exceeds ``rtol``.

    References
    ----------
    Henriksson 2000, eq. (4.6).
    """
    model = TwoMassJoint.from_transfer_parameters(tp, name=name)
    res = coefficient_equations_residual(model, tp)
    if float(np.abs(res).max()) > rtol:
        raise ParameterError(f"solve_coefficient_equations: residual of (4.6) "
                             f"{np.abs(res).max():.3g} > {rtol:g} for {tp}")
    return model


def initial_model(frequency_data: Any, step_data: Any = None, *, nperseg: int | None = None,
                  name: str = "initial values (4.6)") -> TwoMassJoint:
    """Initial two-mass joint from experiments, as the thesis chose its start (sec. 4.4).

    Parameters
    ----------
    frequency_data : IODataset or FrequencyResponseEstimate
        Broadband (PRBS) data, torque -> motor angle, or a response estimated
        from it (e.g. by an ARMAX model).
    step_data : IODataset or StepResponseEstimate, optional
        A torque step with the motor velocity as output; without it, the gain
        and T come from the low-frequency part of the response
        (:func:`low_frequency_parameters`).

    Returns
    -------
    TwoMassJoint
        Physically consistent, from (4.6).

    References
    ----------
    Henriksson 2000, secs. 4.2-4.4, eq. (4.6).
    """
    fr = (frequency_data if isinstance(frequency_data, FrequencyResponseEstimate)
          else estimate_frequency_response(frequency_data, nperseg=nperseg))
    if step_data is None:
        res = resonance_parameters(fr)
        gain, T = low_frequency_parameters(fr, res.wz)
        res = resonance_parameters(fr, T=T)
    else:
        step = (step_data if isinstance(step_data, StepResponseEstimate)
                else step_response_parameters(step_data))
        gain, T = step.gain, step.T
        res = resonance_parameters(fr, T=T)
    tp = transfer_parameters_from_experiments(gain, T, res)
    return solve_coefficient_equations(tp, name=name)
