"""Model validation: residual tests, coherence, spectral estimates, comparisons and their figures.

The analyses return frozen values; the ``plot_*`` functions take those values
and return a :class:`matplotlib.figure.Figure` (Agg canvas, no pyplot state),
so a report can be rendered without a display.  The tools follow what the
thesis inspected for its ARMAX model (Henriksson 2000, Appendix B.1): ``cohere``,
``spa(zi, 100)``, ``resid``, ``zpplot`` and ``idsim`` on validation data.

References
----------
L. Ljung, *System Identification: Theory for the User*, 2nd ed., 1999:
sec. 6.4 (Blackman-Tukey spectral analysis with a lag window, as ``spa``, and
Welch averaging), sec. 16.6 (residual whiteness and independence tests).
P. D. Welch, "The use of fast Fourier transform for the estimation of power
spectra", *IEEE Trans. Audio Electroacoust.* 15 (1967) 70-73.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np
from scipy import signal, stats

from .._core.errors import ParameterError
from .._core.validate import frozen
from ._arx import PolynomialModel, _siso, fit_percent_value

__all__ = [
    "ResidualAnalysis", "residual_analysis",
    "Coherence", "coherence",
    "FrequencyResponse", "spectral_estimate", "model_frequency_response",
    "PoleZeroMap", "pole_zero_map",
    "Comparison", "compare",
    "fit_percent",
    "plot_residuals", "plot_coherence", "plot_bode", "plot_pole_zero", "plot_comparison",
]


def fit_percent(y: Any, yhat: Any) -> float:
    """``100 (1 - ||y - yhat|| / ||y - mean(y)||)`` (%), MATLAB ``compare``'s fit.

    100 is a perfect fit, 0 is no better than the mean, negative is worse.
    """
    y = np.asarray(y, dtype=float).ravel()
    yhat = np.asarray(yhat, dtype=float).ravel()
    if y.shape != yhat.shape:
        raise ParameterError(f"fit_percent: y has {y.size} samples, yhat {yhat.size}: expected equal")
    return fit_percent_value(y, yhat)


def _positive_int(owner: str, name: str, value: Any, minimum: int = 1) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise ParameterError(f"{owner}: {name} = {value!r}: expected an integer >= {minimum}")
    return int(value)


def _confidence(owner: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0 < value < 1:
        raise ParameterError(f"{owner}: confidence = {value!r}: expected a number in (0, 1)")
    return float(value)


def _covariances(x: np.ndarray, z: np.ndarray, max_lag: int) -> np.ndarray:
    """R_xz(tau) = (1/N) sum_t x(t + tau) z(t), tau = -max_lag .. max_lag (biased, by FFT)."""
    N = len(x)
    n = 1 << int(np.ceil(np.log2(2 * N)))
    r = np.fft.irfft(np.fft.rfft(x, n) * np.conj(np.fft.rfft(z, n)), n) / N
    return np.concatenate([r[n - max_lag:], r[:max_lag + 1]])


# --- residual analysis -------------------------------------------------------

@dataclass(frozen=True, eq=False)
class ResidualAnalysis:
    """Whiteness of the residuals and their independence of the input (MATLAB ``resid``).

    Attributes
    ----------
    lags : ndarray
        0 .. max_lag (samples) for :attr:`autocorrelation`.
    autocorrelation : ndarray
        r_e(tau) = R_e(tau) / R_e(0).
    auto_bound : float
        ``z / sqrt(N)``: the confidence band of r_e(tau), tau != 0, for white e.
    cross_lags : ndarray
        -max_lag .. max_lag.  A positive lag correlates e(t) with the past input u(t - tau).
    cross_correlation : ndarray
        r_eu(tau) = R_eu(tau) / sqrt(R_e(0) R_u(0)), R_eu(tau) = (1/N) sum e(t) u(t - tau).
    cross_bound : float
        ``z sqrt(P / N)``, P = sum_k r_e(k) r_u(k) over |k| <= max_lag: the band for
        e independent of u (Ljung 1999, sec. 16.6).
    confidence : float
        e.g. 0.99 (z = 2.58).
    n_samples : int
    residuals : ndarray
        The prediction errors analysed.
    """

    lags: np.ndarray
    autocorrelation: np.ndarray
    auto_bound: float
    cross_lags: np.ndarray
    cross_correlation: np.ndarray
    cross_bound: float
    confidence: float
    n_samples: int
    residuals: np.ndarray
    label: str = ""

    @property
    def white(self) -> bool:
        """All |r_e(tau)|, tau = 1..max_lag, inside the band."""
        return bool(np.all(np.abs(self.autocorrelation[1:]) <= self.auto_bound))

    @property
    def independent(self) -> bool:
        """All |r_eu(tau)| inside the band."""
        return bool(np.all(np.abs(self.cross_correlation) <= self.cross_bound))

    @property
    def auto_outside(self) -> float:
        """Fraction of the lags 1..max_lag whose autocorrelation leaves the band."""
        return float(np.mean(np.abs(self.autocorrelation[1:]) > self.auto_bound))

    @property
    def cross_outside(self) -> float:
        """Fraction of the lags whose cross-correlation leaves the band."""
        return float(np.mean(np.abs(self.cross_correlation) > self.cross_bound))


def residual_analysis(model: PolynomialModel, data: Any, *, max_lag: int = 25,
                      confidence: float = 0.99, label: str = "") -> ResidualAnalysis:
    """Residual autocorrelation and input-residual cross-correlation with confidence bands.

    Parameters
    ----------
    model : fitted ARX/ARMAX (anything with ``residuals(data)`` and ``_t0``), or None
        With ``None`` the output of ``data`` is taken as the residual sequence.
    data : IODataset
        Validation (or estimation) data, one input and one output.
    max_lag : int
        Largest lag (samples); MATLAB's default is 25.
    confidence : float
        Of the bands (MATLAB ``resid``: 0.99).

    References
    ----------
    Ljung 1999, sec. 16.6.
    """
    owner = "residual_analysis"
    max_lag = _positive_int(owner, "max_lag", max_lag)
    confidence = _confidence(owner, confidence)
    u, y, _ = _siso(data, owner)
    if model is None:
        e = y
    else:
        e = np.asarray(model.residuals(data), dtype=float)
        u = u[len(u) - len(e):]
    N = len(e)
    if N <= 2 * max_lag:
        raise ParameterError(f"{owner}: {N} residuals are too few for max_lag = {max_lag}: "
                             f"expected more than {2 * max_lag}")
    e = e - e.mean()
    uc = u - u.mean()
    Re = _covariances(e, e, max_lag)
    Ru = _covariances(uc, uc, max_lag)
    Reu = _covariances(e, uc, max_lag)
    if Re[max_lag] == 0 or Ru[max_lag] == 0:
        raise ParameterError(f"{owner}: the {'residuals' if Re[max_lag] == 0 else 'input'} "
                             "are identically zero: no correlation to analyse")
    re, ru = Re / Re[max_lag], Ru / Ru[max_lag]
    z = float(stats.norm.ppf(0.5 + confidence / 2))
    P = float(np.sum(re * ru))
    return ResidualAnalysis(
        lags=frozen(np.arange(max_lag + 1)),
        autocorrelation=frozen(re[max_lag:]),
        auto_bound=z / math.sqrt(N),
        cross_lags=frozen(np.arange(-max_lag, max_lag + 1)),
        cross_correlation=frozen(Reu / math.sqrt(Re[max_lag] * Ru[max_lag])),
        cross_bound=z * math.sqrt(max(P, 0.0) / N),
        confidence=confidence, n_samples=N, residuals=frozen(e), label=label)


# --- coherence and spectral estimates -----------------------------------------

@dataclass(frozen=True, eq=False)
class Coherence:
    """Magnitude-squared coherence |Phi_yu|^2 / (Phi_u Phi_y) by Welch averaging.

    Attributes
    ----------
    frequency : ndarray
        Hz, 0 .. Nyquist.
    values : ndarray
        In [0, 1]; near 1 where y is linearly explained by u.
    nperseg : int
        Segment length of the averaging.
    Ts : float
    """

    frequency: np.ndarray
    values: np.ndarray
    nperseg: int
    Ts: float
    label: str = ""

    @property
    def omega(self) -> np.ndarray:
        """Angular frequencies (rad/s)."""
        return 2 * np.pi * self.frequency


def _segment(owner: str, nperseg: Any, N: int) -> int:
    if nperseg is None:
        return int(min(256, max(8, N // 8)))
    nperseg = _positive_int(owner, "nperseg", nperseg, 4)
    if nperseg > N:
        raise ParameterError(f"{owner}: nperseg = {nperseg}: expected at most N = {N} samples")
    return nperseg


def coherence(data: Any, *, nperseg: int | None = None, label: str = "") -> Coherence:
    """Coherence between input and output (MATLAB ``cohere``; :func:`scipy.signal.coherence`).

    Parameters
    ----------
    data : IODataset
    nperseg : int, optional
        Welch segment length; default ``min(256, N // 8)`` (Hann windows, 50 % overlap).
    """
    u, y, Ts = _siso(data, "coherence")
    n = _segment("coherence", nperseg, len(u))
    f, C = signal.coherence(u, y, fs=1.0 / Ts, nperseg=n)
    return Coherence(frequency=frozen(f), values=frozen(C), nperseg=n, Ts=Ts, label=label)


@dataclass(frozen=True, eq=False)
class FrequencyResponse:
    """A frequency response G(e^{i w Ts}) at angular frequencies ``omega``: a model's or
    one estimated from data by spectral analysis.

    Attributes
    ----------
    omega : ndarray
        rad/s.
    response : ndarray of complex
    method : str
        ``"model"``, ``"blackman-tukey"`` or ``"welch"``.
    Ts : float
        Sample time (s); 0 for a continuous-time model.
    window : int or None
        Lag window M (Blackman-Tukey) or segment length (Welch).
    input_spectrum, output_spectrum, noise_spectrum : ndarray or None
        Phi_u, Phi_y and Phi_v = Phi_y - |Phi_yu|^2 / Phi_u of the estimate (scaled by
        Ts, as MATLAB's ``spa``), None for a model.
    coherence : ndarray or None
        |Phi_yu|^2 / (Phi_u Phi_y) of the estimate.
    label : str
    """

    omega: np.ndarray
    response: np.ndarray
    method: str
    Ts: float
    window: int | None = None
    input_spectrum: np.ndarray | None = None
    output_spectrum: np.ndarray | None = None
    noise_spectrum: np.ndarray | None = None
    coherence: np.ndarray | None = None
    label: str = ""

    @property
    def magnitude(self) -> np.ndarray:
        return np.abs(self.response)

    @property
    def phase_deg(self) -> np.ndarray:
        """Unwrapped phase (degrees), shifted by whole turns so the first value lies in
        (-180, 180] (models and estimates then share a branch)."""
        phase = np.degrees(np.unwrap(np.angle(self.response)))
        return phase - 360.0 * np.round(phase[0] / 360.0) if phase.size else phase

    def at(self, omega: float) -> complex:
        """The response at the listed frequency nearest ``omega`` (rad/s)."""
        return complex(self.response[int(np.argmin(np.abs(self.omega - omega)))])


def spectral_estimate(data: Any, method: str = "blackman-tukey", *, lag_window: int | None = None,
                      nperseg: int | None = None, omega: Any = None,
                      label: str = "") -> FrequencyResponse:
    """Frequency response G = Phi_yu / Phi_u estimated from data.

    Parameters
    ----------
    data : IODataset
    method : {"blackman-tukey", "welch"}
        ``"blackman-tukey"``: covariances R_yu, R_u up to lag M, weighted by the Hann
        lag window ``W(tau) = (1 + cos(pi tau / M)) / 2`` and Fourier transformed, as
        MATLAB's ``spa(data, M)`` (the thesis used M = 100).  ``"welch"``: averaged
        periodograms (:func:`scipy.signal.csd` / :func:`scipy.signal.welch`).
    lag_window : int, optional
        M for Blackman-Tukey; default ``min(30, N // 10)`` (``spa``'s default).
    nperseg : int, optional
        Segment length for Welch; default ``min(256, N // 8)``.
    omega : array_like, optional
        Frequencies (rad/s) for Blackman-Tukey; default ``spa``'s 128 points
        ``(1..128) / 128 * pi / Ts``.  Welch returns its own FFT grid.

    References
    ----------
    Ljung 1999, sec. 6.4 (Blackman-Tukey and Welch).
    Henriksson 2000, Appendix B.1 (``spa(zi, 100)``).
    """
    owner = "spectral_estimate"
    u, y, Ts = _siso(data, owner)
    N = len(u)
    u = u - u.mean()
    y = y - y.mean()
    if method == "blackman-tukey":
        M = min(30, N // 10) if lag_window is None else _positive_int(owner, "lag_window", lag_window)
        if M < 1 or M >= N:
            raise ParameterError(f"{owner}: lag_window = {M}: expected 1 <= M < N = {N}")
        if omega is None:
            omega = np.arange(1, 129) / 128 * np.pi / Ts
        omega = np.asarray(omega, dtype=float).ravel()
        if omega.size == 0 or not np.all(np.isfinite(omega)):
            raise ParameterError(f"{owner}: omega: expected finite frequencies (rad/s)")
        tau = np.arange(-M, M + 1)
        W = 0.5 * (1 + np.cos(np.pi * tau / M))
        E = np.exp(-1j * np.outer(omega * Ts, tau)) * W          # (n_freq, 2M+1)
        Phi_u = Ts * np.real(E @ _covariances(u, u, M))
        Phi_y = Ts * np.real(E @ _covariances(y, y, M))
        Phi_yu = Ts * (E @ _covariances(y, u, M))
        window = M
    elif method == "welch":
        n = _segment(owner, nperseg, N)
        fs = 1.0 / Ts
        f, Phi_u = signal.welch(u, fs=fs, nperseg=n)
        _, Phi_y = signal.welch(y, fs=fs, nperseg=n)
        _, Phi_yu = signal.csd(u, y, fs=fs, nperseg=n)       # E[conj(U) Y]: G Phi_u
        omega = 2 * np.pi * f
        # one-sided densities per Hz -> two-sided (measure d omega / 2 pi), as spa's Ts-scaled ones
        Phi_u, Phi_y, Phi_yu = (x / 2 for x in (Phi_u, Phi_y, Phi_yu))
        window = n
    else:
        raise ParameterError(f"{owner}: method = {method!r}: expected 'blackman-tukey' or 'welch'")
    with np.errstate(divide="ignore", invalid="ignore"):
        G = Phi_yu / Phi_u
        coh = np.abs(Phi_yu) ** 2 / (Phi_u * Phi_y)
    noise = np.clip(Phi_y - np.abs(Phi_yu) ** 2 / np.where(Phi_u > 0, Phi_u, np.inf), 0.0, None)
    return FrequencyResponse(omega=frozen(omega), response=frozen(G), method=method, Ts=Ts,
                             window=window, input_spectrum=frozen(Phi_u),
                             output_spectrum=frozen(Phi_y), noise_spectrum=frozen(noise),
                             coherence=frozen(coh), label=label)


def _lti(model: Any):
    """A python-control LTI system for a polynomial model, a TwoMassJoint or an LTI."""
    if isinstance(model, PolynomialModel):
        return model.to_transfer_function()
    if hasattr(model, "to_statespace"):
        return model.to_statespace()
    import control

    if isinstance(model, control.LTI):
        return model
    raise ParameterError(f"model = {type(model).__name__}: expected an ARX/ARMAX model, a "
                         "TwoMassJoint or a python-control system")


def model_frequency_response(model: Any, omega: Any, *, label: str = "") -> FrequencyResponse:
    """The frequency response of a model at ``omega`` (rad/s).

    ``model``: a fitted ARX/ARMAX (B/A at z = e^{i w Ts}), a ``TwoMassJoint``
    (continuous, s = i w) or a python-control LTI system.
    """
    omega = np.asarray(omega, dtype=float).ravel()
    if isinstance(model, PolynomialModel):
        return FrequencyResponse(omega=frozen(omega), response=frozen(model.frequency_response(omega)),
                                 method="model", Ts=model.Ts_, label=label)
    sys = _lti(model)
    dt = sys.dt if sys.dt not in (None, True) else 0.0
    s = np.exp(1j * omega * dt) if dt else 1j * omega
    resp = np.asarray(sys(s)).reshape(-1)
    return FrequencyResponse(omega=frozen(omega), response=frozen(resp), method="model",
                             Ts=float(dt), label=label)


# --- poles and zeros ---------------------------------------------------------

@dataclass(frozen=True, eq=False)
class PoleZeroMap:
    """Poles and zeros of a model: z plane when ``Ts > 0``, s plane when ``Ts == 0``."""

    poles: np.ndarray
    zeros: np.ndarray
    Ts: float
    label: str = ""

    @property
    def stable(self) -> bool:
        """All poles strictly inside the unit circle (discrete) or the left half plane,
        with a margin for rounding (an integrator computed at -1e-13 is not stable)."""
        if self.Ts > 0:
            return bool(np.all(np.abs(self.poles) < 1 - 1e-9))
        scale = max(1.0, float(np.max(np.abs(self.poles)))) if self.poles.size else 1.0
        return bool(np.all(self.poles.real < -1e-9 * scale))


def pole_zero_map(model: Any, *, label: str = "") -> PoleZeroMap:
    """Poles and zeros of a fitted ARX/ARMAX model, a TwoMassJoint or an LTI system."""
    if isinstance(model, PolynomialModel):
        return PoleZeroMap(poles=frozen(model.poles_), zeros=frozen(model.zeros_), Ts=model.Ts_,
                           label=label)
    sys = _lti(model)
    dt = sys.dt if sys.dt not in (None, True) else 0.0
    return PoleZeroMap(poles=frozen(np.asarray(sys.poles(), complex)),
                       zeros=frozen(np.asarray(sys.zeros(), complex)), Ts=float(dt), label=label)


# --- measured versus model -----------------------------------------------------

@dataclass(frozen=True, eq=False)
class Comparison:
    """Measured output and a model's simulation or one-step prediction on the same data."""

    t: np.ndarray
    measured: np.ndarray
    model_output: np.ndarray
    kind: str
    fit_percent: float
    label: str = ""


def compare(model: PolynomialModel, data: Any, kind: str = "simulation", *,
            initial: str = "estimate", label: str = "") -> Comparison:
    """Simulate (or predict one step ahead) ``model`` on ``data`` and measure the fit.

    The one-step prediction drops the first ``t0`` samples (their regressors reach
    before the record); see :meth:`~forcekit.identification.ARX.fit_percent`.
    """
    u, y, Ts = _siso(data, "compare")
    t = np.arange(len(y)) * Ts
    if kind == "simulation":
        out = model.simulate(data, initial=initial)
    elif kind == "prediction":
        t0 = model._t0
        out, y, t = model.predict(data)[t0:], y[t0:], t[t0:]
    else:
        raise ParameterError(f"compare: kind = {kind!r}: expected 'simulation' or 'prediction'")
    return Comparison(t=frozen(t), measured=frozen(y), model_output=frozen(out), kind=kind,
                      fit_percent=fit_percent_value(y, out), label=label)


# --- figures -----------------------------------------------------------------

def _figure(rows: int, height: float):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(6.4, height), layout="constrained")
    FigureCanvasAgg(fig)
    return fig, fig.subplots(rows, 1, squeeze=False)[:, 0]


def _many(items: Sequence[Any], cls: type, name: str) -> tuple[Any, ...]:
    items = tuple(items)
    if not items or not all(isinstance(i, cls) for i in items):
        raise ParameterError(f"{name}: expected one or more {cls.__name__} values")
    return items


def plot_residuals(analysis: ResidualAnalysis, *, title: str | None = None):
    """Autocorrelation of the residuals and their cross-correlation with the input,
    with the confidence bands (the two panels of MATLAB ``resid``)."""
    (analysis,) = _many([analysis], ResidualAnalysis, "plot_residuals")
    fig, (ax1, ax2) = _figure(2, 5.0)
    pct = f"{analysis.confidence * 100:g} %"
    ax1.stem(analysis.lags, analysis.autocorrelation, basefmt=" ")
    ax1.axhspan(-analysis.auto_bound, analysis.auto_bound, color="0.85", label=f"{pct} band")
    ax1.set_ylabel("r_e(tau)")
    ax1.set_title(title or "Correlation function of residuals", fontsize="medium")
    ax1.legend(loc="upper right", fontsize="small")
    ax2.stem(analysis.cross_lags, analysis.cross_correlation, basefmt=" ")
    ax2.axhspan(-analysis.cross_bound, analysis.cross_bound, color="0.85")
    ax2.set_ylabel("r_eu(tau)")
    ax2.set_xlabel("lag (samples)")
    for ax in (ax1, ax2):
        ax.grid(True, alpha=0.4)
    return fig


def plot_coherence(*coherences: Coherence, title: str | None = None):
    """Coherence against frequency (rad/s, logarithmic)."""
    coherences = _many(coherences, Coherence, "plot_coherence")
    fig, (ax,) = _figure(1, 3.2)
    for c in coherences:
        keep = c.omega > 0
        ax.semilogx(c.omega[keep], c.values[keep], label=c.label or None)
    ax.set_ylim(0, 1.05)
    ax.set_xlabel("frequency (rad/sec)")
    ax.set_ylabel("coherence")
    ax.set_title(title or "Coherence of input and output", fontsize="medium")
    ax.grid(True, which="both", alpha=0.4)
    if any(c.label for c in coherences):
        ax.legend(fontsize="small")
    return fig


def plot_bode(*responses: FrequencyResponse, title: str | None = None):
    """Bode diagram of models and spectral estimates (estimates dotted), e.g. a fitted
    ARMAX over ``spa``'s estimate as in the thesis' Fig. 4.4."""
    responses = _many(responses, FrequencyResponse, "plot_bode")
    fig, (ax_m, ax_p) = _figure(2, 5.4)
    for r in responses:
        keep = r.omega > 0
        style = "-" if r.method == "model" else ":"
        label = r.label or (r.method if r.method != "model" else "model")
        ax_m.loglog(r.omega[keep], r.magnitude[keep], style, label=label)
        ax_p.semilogx(r.omega[keep], r.phase_deg[keep], style)
    ax_m.set_ylabel("amplitude")
    ax_p.set_ylabel("phase (deg)")
    ax_p.set_xlabel("frequency (rad/sec)")
    ax_m.set_title(title or "Bode diagram", fontsize="medium")
    ax_m.legend(fontsize="small")
    for ax in (ax_m, ax_p):
        ax.grid(True, which="both", alpha=0.4)
    return fig


def plot_pole_zero(*maps: PoleZeroMap, title: str | None = None):
    """Poles (x) and zeros (o), with the unit circle for discrete-time models.

    The axes are the z plane (dimensionless) for discrete-time models and the s
    plane (real part in 1/s, imaginary part in rad/s) for continuous-time ones.
    """
    maps = _many(maps, PoleZeroMap, "plot_pole_zero")
    fig, (ax,) = _figure(1, 5.0)
    if any(m.Ts > 0 for m in maps):
        phi = np.linspace(0, 2 * np.pi, 400)
        ax.plot(np.cos(phi), np.sin(phi), color="0.6", linewidth=0.8)
        ax.set_aspect("equal")
    for i, m in enumerate(maps):
        color = f"C{i}"
        ax.plot(m.poles.real, m.poles.imag, "x", color=color, markersize=8,
                label=f"{m.label + ': ' if m.label else ''}poles")
        ax.plot(m.zeros.real, m.zeros.imag, "o", color=color, fillstyle="none", markersize=8,
                label=f"{m.label + ': ' if m.label else ''}zeros")
    ax.axhline(0, color="0.8", linewidth=0.6)
    ax.axvline(0, color="0.8", linewidth=0.6)
    if all(m.Ts > 0 for m in maps):
        ax.set_xlabel("Re z")
        ax.set_ylabel("Im z")
    elif not any(m.Ts > 0 for m in maps):
        ax.set_xlabel("Re s (1/s)")
        ax.set_ylabel("Im s (rad/s)")
    else:  # mixed: z is dimensionless, s in 1/s
        ax.set_xlabel("Re z, or Re s (1/s)")
        ax.set_ylabel("Im z, or Im s (rad/s)")
    ax.set_title(title or "Poles (x) and zeros (o)", fontsize="medium")
    ax.legend(fontsize="small")
    return fig


def plot_comparison(*comparisons: Comparison, title: str | None = None):
    """Measured output against each model's output, with the fits in the legend."""
    comparisons = _many(comparisons, Comparison, "plot_comparison")
    fig, (ax,) = _figure(1, 3.6)
    first = comparisons[0]
    ax.plot(first.t, first.measured, color="black", linewidth=1.0, label="measured")
    for c in comparisons:
        what = "simulated" if c.kind == "simulation" else "predicted"
        ax.plot(c.t, c.model_output, linewidth=1.0,
                label=f"{c.label or what}: fit {c.fit_percent:.1f} %")
    ax.set_xlabel("time (sec)")
    ax.set_ylabel("output")
    ax.set_title(title or "Measured and model output", fontsize="medium")
    ax.grid(True, alpha=0.4)
    ax.legend(fontsize="small")
    return fig
