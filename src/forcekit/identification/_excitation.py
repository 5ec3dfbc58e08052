"""Excitation signals for identification experiments, and open-loop responses.

Every generator returns a frozen :class:`Excitation`: samples ``u[k]`` at
``t[k] = k Ts``, k = 0..N-1 with ``N = duration / Ts``, the generator's
settings as metadata, and :meth:`Excitation.as_signal` to drive the simulator
(a zero-order-hold :class:`Samples` signal, or a linear :class:`~forcekit.signals.Table`).

Limits are checked, never silently enforced: every generator takes ``limit``
(bound on ``|u|``, e.g. the actuator's torque limit) and ``rate_limit`` (bound
on the per-sample rate ``|u[k+1] - u[k]| / Ts``, which is what a per-cycle
rate limiter sees) and raises :class:`~forcekit.ParameterError` when the
requested signal would break them.  Within its own settings a signal is exact:
a PRBS takes exactly ``offset +- amplitude``, a multisine's largest sample is
exactly ``offset + amplitude`` or ``offset - amplitude``.

Random choices (the PRBS shift register's start state, random phases) come
from a seeded :class:`numpy.random.Generator`: the same seed gives the same
signal.

References
----------
D. Henriksson, *Observer-based Impedance Control in Robotics*, MSc thesis,
Lund Institute of Technology, 2000, sec. 3.2 (excitation: steps, ramps,
sinusoids, PRBS) and sec. 4.2 (open-loop PRBS with a dominating frequency of
20 Hz, torque within +-0.6 Nm, 25 s).
L. Ljung, *System Identification: Theory for the User*, 2nd ed., 1999,
sec. 13.3 (PRBS, multisines, chirps).
M. R. Schroeder, "Synthesis of low-peak-factor signals and binary sequences
with low autocorrelation", IEEE Trans. Inf. Theory 16(1), 1970, pp. 85-89.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any, Literal

import numpy as np

from .._core import validate as v
from .._core.errors import ParameterError, SamplingError
from ..signals import Table
from ._data import IODataset

__all__ = [
    "Excitation",
    "Samples",
    "prbs",
    "step",
    "ramp",
    "sinusoid",
    "chirp",
    "multisine",
    "thesis_prbs",
    "open_loop_response",
]

Hold = Literal["zoh", "linear"]
Seed = int | np.random.Generator
_GRID_RTOL = 1e-9     # a time that should be a whole number of samples, to this relative error


# ------------------------------------------------------------------ values
@dataclass(frozen=True, eq=False)
class Samples:
    """A zero-order-hold signal: ``values[k]`` holds on ``[start + k Ts, start + (k+1) Ts)``.

    Before ``start`` the first value holds, after the last period the last one.
    The derivative is zero everywhere (the jumps are not differentiable), which
    is how a digital-to-analogue converter outputs a sampled signal.  It
    satisfies the :class:`forcekit.signals.Signal` protocol, so it can be a
    simulator ``reference``.

    Parameters
    ----------
    values : array_like, shape (N,)
        Finite samples, N >= 1; stored read-only.
    Ts : float
        Hold period (s), > 0.
    start : float
        Time of the first sample (s).
    """

    values: np.ndarray
    Ts: float
    start: float = 0.0

    def __post_init__(self) -> None:
        vals = np.array(self.values, dtype=float).reshape(-1)
        if vals.size < 1 or not np.all(np.isfinite(vals)):
            raise ParameterError(f"Samples.values: {vals.size} values: expected >= 1 finite values")
        vals.setflags(write=False)
        object.__setattr__(self, "values", vals)
        object.__setattr__(self, "Ts", v.positive("Samples.Ts", self.Ts))
        object.__setattr__(self, "start", v.real("Samples.start", self.start))

    def index(self, t: np.ndarray) -> np.ndarray:
        """Index of the sample holding at each time (times on the grid map to their own sample)."""
        k = np.floor((np.asarray(t, float) - self.start) / self.Ts + 1e-9)
        return np.clip(k, 0, self.values.size - 1).astype(np.intp)

    def value(self, t: np.ndarray) -> np.ndarray:
        return self.values[self.index(t)]

    def derivative(self, t: np.ndarray) -> np.ndarray:
        return np.zeros(np.shape(t))


@dataclass(frozen=True, eq=False, repr=False)
class Excitation:
    """A sampled excitation signal: ``u[k]`` at ``t[k] = k Ts``.

    Parameters
    ----------
    u : array_like, shape (N,)
        Finite samples, N >= 2; stored read-only.
    Ts : float
        Sample time (s), > 0.
    kind : str
        Generator name ('prbs', 'step', 'ramp', 'sinusoid', 'chirp', 'multisine', ...).
    hold : {'zoh', 'linear'}
        How :meth:`as_signal` reads between samples by default: held (PRBS,
        steps) or linearly interpolated (ramps, sinusoids, chirps, multisines).
    settings : mapping
        The generator's settings and derived values (clock period, frequencies,
        phases, seed, ...); stored as a read-only mapping.
    name : str
        Free text.
    """

    u: np.ndarray
    Ts: float
    kind: str = "custom"
    hold: Hold = "zoh"
    settings: Mapping[str, Any] = field(default_factory=dict)
    name: str = ""

    def __post_init__(self) -> None:
        u = np.array(self.u, dtype=float).reshape(-1)
        if u.size < 2:
            raise ParameterError(f"Excitation.u: {u.size} samples: expected N >= 2")
        if not np.all(np.isfinite(u)):
            i = int(np.flatnonzero(~np.isfinite(u))[0])
            raise ParameterError(f"Excitation.u[{i}] = {u[i]}: expected finite samples")
        u.setflags(write=False)
        object.__setattr__(self, "u", u)
        try:
            Ts = v.positive("Excitation.Ts", self.Ts)
        except ParameterError as exc:
            raise SamplingError(str(exc)) from None
        object.__setattr__(self, "Ts", Ts)
        if self.hold not in ("zoh", "linear"):
            raise ParameterError(f"Excitation.hold = {self.hold!r}: expected 'zoh' or 'linear'")
        object.__setattr__(self, "settings", MappingProxyType(dict(self.settings)))

    @property
    def N(self) -> int:
        """Number of samples."""
        return int(self.u.size)

    @property
    def t(self) -> np.ndarray:
        """Sample times ``k Ts`` (s)."""
        return np.arange(self.N) * self.Ts

    @property
    def duration(self) -> float:
        """``N Ts`` (s): the last sample holds for one period."""
        return self.N * self.Ts

    @property
    def peak(self) -> float:
        """``max |u|``."""
        return float(np.max(np.abs(self.u)))

    @property
    def max_rate(self) -> float:
        """Largest per-sample rate ``max |u[k+1] - u[k]| / Ts`` (units/s)."""
        return float(np.max(np.abs(np.diff(self.u)))) / self.Ts

    @property
    def crest_factor(self) -> float:
        """``max |u - mean| / rms(u - mean)`` (1 for a binary signal, sqrt(2) for a sine)."""
        x = self.u - self.u.mean()
        rms = float(np.sqrt(np.mean(x * x)))
        return float(np.max(np.abs(x))) / rms if rms > 0 else math.inf

    def as_signal(self, hold: Hold | None = None) -> Samples | Table:
        """The excitation as a :class:`forcekit.signals.Signal` for the simulator.

        ``hold='zoh'`` gives :class:`Samples` (each value holds for Ts),
        ``'linear'`` a :class:`~forcekit.signals.Table` through the samples;
        default :attr:`hold`.  At the sample times both equal ``u``.  After the
        last sample both hold its value.
        """
        hold = self.hold if hold is None else hold
        if hold == "zoh":
            return Samples(self.u, self.Ts)
        if hold == "linear":
            return Table(tuple(self.t.tolist()), tuple(self.u.tolist()))
        raise ParameterError(f"hold = {hold!r}: expected 'zoh' or 'linear'")

    def to_dataset(self, y: Any, **kwargs: Any) -> IODataset:
        """Pair these input samples with measured outputs ``y`` (same N)."""
        return IODataset.from_arrays(self.u, y, self.Ts, **kwargs)

    def __repr__(self) -> str:
        label = f" {self.name!r}" if self.name else ""
        return (f"<Excitation {self.kind}{label}: N={self.N}, Ts={self.Ts:g} s, "
                f"range [{self.u.min():g}, {self.u.max():g}]>")


# ------------------------------------------------------------------ helpers
def _grid(duration: Any, Ts: Any) -> tuple[int, float]:
    try:
        Ts = v.positive("Ts", Ts)
        duration = v.positive("duration", duration)
    except ParameterError as exc:
        raise SamplingError(str(exc)) from None
    n = round(duration / Ts)
    if abs(n * Ts - duration) > _GRID_RTOL * duration:
        raise SamplingError(f"duration = {duration!r} s: expected a whole number of samples of "
                            f"Ts = {Ts!r} s (nearest: {n * Ts:g} s)")
    if n < 2:
        raise SamplingError(f"duration = {duration!r} s with Ts = {Ts!r} s gives {n} sample(s): "
                            "expected at least 2")
    return int(n), Ts


def _rng(seed: Any) -> tuple[np.random.Generator, int | None]:
    if isinstance(seed, np.random.Generator):
        return seed, None
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ParameterError(f"seed = {seed!r}: expected an integer >= 0 or a numpy Generator")
    return np.random.default_rng(int(seed)), int(seed)


def _check_range(kind: str, lo: float, hi: float, limit: float) -> None:
    if max(abs(lo), abs(hi)) > limit:
        raise ParameterError(f"{kind}: the signal spans [{lo:g}, {hi:g}], beyond limit = {limit:g} "
                             "(|u| <= limit): expected a smaller amplitude or offset")


def _limits(limit: Any, rate_limit: Any) -> tuple[float, float]:
    return (v.positive("limit", limit, allow_inf=True),
            v.positive("rate_limit", rate_limit, allow_inf=True))


def _finish(kind: str, u: np.ndarray, Ts: float, hold: Hold, settings: dict[str, Any],
            lo: float, hi: float, limit: float, rate_limit: float, name: str) -> Excitation:
    """Clip rounding beyond [lo, hi] away, then check the amplitude and rate limits."""
    u = np.clip(u, lo, hi)
    _check_range(kind, float(u.min()), float(u.max()), limit)
    rate = float(np.max(np.abs(np.diff(u)))) / Ts
    if rate > rate_limit * (1 + 1e-12):
        k = int(np.argmax(np.abs(np.diff(u))))
        raise ParameterError(
            f"{kind}: the change from sample {k} to {k + 1} is {abs(u[k + 1] - u[k]):g} in "
            f"Ts = {Ts:g} s, a rate of {rate:g}/s beyond rate_limit = {rate_limit:g}/s: expected "
            "a smaller amplitude, a lower frequency or a longer clock period")
    return Excitation(u, Ts, kind=kind, hold=hold, settings=settings, name=name)


def _real(name: str, value: Any) -> float:
    return v.real(name, value)


def _below_nyquist(name: str, f: float, Ts: float) -> float:
    f = v.positive(name, f)
    if f >= 0.5 / Ts:
        raise SamplingError(f"{name} = {f:g} Hz: expected a frequency below the Nyquist "
                            f"frequency 1/(2 Ts) = {0.5 / Ts:g} Hz")
    return f


# --------------------------------------------------------------- generators
def prbs(duration: float, Ts: float, *, amplitude: float, dominating_frequency: float | None = None,
         clock_period: float | None = None, offset: float = 0.0,
         method: Literal["mls", "random"] = "mls", nbits: int | None = None, seed: Seed = 0,
         limit: float = math.inf, rate_limit: float = math.inf, name: str = "") -> Excitation:
    """Pseudo-random binary sequence switching between ``offset +- amplitude``.

    Each bit holds for one clock period ``Tc`` (a whole number of samples).
    The sampled spectrum is that of a held white binary signal,

        Phi(f) ~ Tc sinc^2(f Tc)   (continuous-time approximation),

    flat at low frequency and zero at multiples of 1/Tc.  The thesis' "dominating
    frequency" ``f_d`` is read as the upper edge of the excited band in the
    convention of MATLAB's ``idinput`` (band ``[0, B]`` of the Nyquist frequency
    with clock period ``Ts / B`` samples), which gives

        Tc = 1 / (2 f_d):

    the fastest alternation ``+ - + -`` is a square wave of frequency f_d and
    the spectrum of the switching ``u[k+1] - u[k]`` peaks at f_d; the spectrum
    of u itself has fallen to 4/pi^2 (-3.9 dB) of its low-frequency level at
    f_d (half power at about 0.9 f_d), has its first zero at 2 f_d, and holds
    about 78 % of the power below f_d and 92 % below 2 f_d.  At Ts = 5 ms,
    f_d = 20 Hz is a clock period of 25 ms = 5 samples (thesis sec. 4.2,
    Fig 4.3); the fastest possible f_d is the Nyquist frequency (Tc = Ts).

    Parameters
    ----------
    duration, Ts : float
        Length and sample time (s); duration a whole number of samples.
    amplitude : float
        Half the distance between the two levels (> 0).
    dominating_frequency : float, optional
        f_d (Hz); ``Tc = 1/(2 f_d)`` must be a whole number of samples.
    clock_period : float, optional
        Tc (s) directly (a whole number of samples); give at most one of the
        two (default Tc = Ts).
    offset : float
        Mean level.
    method : {'mls', 'random'}
        'mls': a maximum-length shift-register sequence
        (:func:`scipy.signal.max_len_seq`) of ``nbits`` bits, period
        ``2**nbits - 1`` clock periods, started from a random non-zero state;
        'random': independent fair bits.
    nbits : int, optional
        Register length for 'mls' (default: the smallest whose period covers
        the duration, at least 3).
    seed : int or numpy.random.Generator
        Random source for the start state or the bits.
    limit, rate_limit : float
        ``|u| <= limit`` and ``|u[k+1]-u[k]|/Ts <= rate_limit`` must hold, else
        ParameterError; a PRBS switch is a jump of ``2 amplitude`` in one sample.
    name : str

    Returns
    -------
    Excitation
        ``hold='zoh'``; settings hold ``clock_period``, ``clock_samples``,
        ``dominating_frequency``, ``nbits``, ``sequence_period``, ``seed`` ...

    References
    ----------
    Henriksson 2000, sec. 4.2; Ljung 1999, sec. 13.3 (PRBS, its spectrum and
    clock period); Söderström & Stoica, *System Identification*, 1989, sec. 5.2.
    """
    n, Ts = _grid(duration, Ts)
    amplitude = v.positive("amplitude", amplitude)
    offset = _real("offset", offset)
    limit, rate_limit = _limits(limit, rate_limit)
    if dominating_frequency is not None and clock_period is not None:
        raise ParameterError("dominating_frequency and clock_period are both given: expected one "
                             "(clock_period = 1 / (2 dominating_frequency))")
    if dominating_frequency is not None:
        clock_period = 1.0 / (2.0 * v.positive("dominating_frequency", dominating_frequency))
    elif clock_period is None:
        clock_period = Ts
    clock_period = v.positive("clock_period", clock_period)
    m = round(clock_period / Ts)
    if m < 1 or abs(m * Ts - clock_period) > 1e-6 * clock_period:
        near = sorted({max(1, math.floor(clock_period / Ts)), max(1, math.ceil(clock_period / Ts))})
        raise SamplingError(
            f"prbs: clock period {clock_period:g} s is not a whole number of samples of "
            f"Ts = {Ts:g} s: expected one of {[k * Ts for k in near]} s (dominating frequencies "
            f"{[round(1 / (2 * k * Ts), 9) for k in near]} Hz)")
    _check_range("prbs", offset - amplitude, offset + amplitude, limit)
    rng, seed_used = _rng(seed)
    n_bits = -(-n // m)
    settings: dict[str, Any] = {"amplitude": amplitude, "offset": offset, "clock_period": m * Ts,
                                "clock_samples": m, "dominating_frequency": 1 / (2 * m * Ts),
                                "method": method, "seed": seed_used}
    if method == "mls":
        from scipy.signal import max_len_seq

        if nbits is None:
            nbits = max(3, math.ceil(math.log2(n_bits + 1)))
        if isinstance(nbits, bool) or not isinstance(nbits, (int, np.integer)) or \
                not 2 <= nbits <= 32:
            raise ParameterError(f"nbits = {nbits!r}: expected an integer in [2, 32]")
        state = np.zeros(int(nbits), dtype=np.int8)
        while not state.any():
            state = rng.integers(0, 2, int(nbits)).astype(np.int8)
        bits, _ = max_len_seq(int(nbits), state=state, length=n_bits)
        settings.update(nbits=int(nbits), sequence_period=(2 ** int(nbits) - 1) * m * Ts)
    elif method == "random":
        bits = rng.integers(0, 2, n_bits)
    else:
        raise ParameterError(f"method = {method!r}: expected 'mls' or 'random'")
    levels = np.where(np.asarray(bits) > 0, offset + amplitude, offset - amplitude)
    u = np.repeat(levels, m)[:n]
    return _finish("prbs", u, Ts, "zoh", settings, offset - amplitude, offset + amplitude,
                   limit, rate_limit, name)


def thesis_prbs(seed: Seed = 0) -> Excitation:
    """The PRBS of Henriksson 2000, sec. 4.2 / Fig 4.3: 25 s at 5 ms, +-0.6 Nm, f_d = 20 Hz.

    The thesis does not print the sequence itself; this is a maximum-length
    sequence with the stated settings (clock period 25 ms, see :func:`prbs`).
    """
    return prbs(25.0, 0.005, amplitude=0.6, dominating_frequency=20.0, seed=seed,
                name="PRBS of Henriksson 2000, Fig 4.3")


def step(duration: float, Ts: float, *, amplitude: float, start: float = 0.0,
         offset: float = 0.0, limit: float = math.inf, rate_limit: float = math.inf,
         name: str = "") -> Excitation:
    """``offset`` before ``start``, ``offset + amplitude`` from the first sample at or after it.

    The thesis' velocity step response (sec. 4.2, Fig 4.2) is about
    ``step(4.0, 0.005, amplitude=0.1)`` (Nm).  A step is a jump of
    ``|amplitude|`` in one sample: with a ``rate_limit`` below
    ``|amplitude| / Ts`` it raises -- use :func:`ramp` instead.

    References
    ----------
    Henriksson 2000, sec. 3.2 and 4.2.
    """
    n, Ts = _grid(duration, Ts)
    amplitude, offset, start = _real("amplitude", amplitude), _real("offset", offset), \
        _real("start", start)
    limit, rate_limit = _limits(limit, rate_limit)
    k0 = max(0, math.ceil(start / Ts - 1e-9))
    if k0 >= n:
        raise ParameterError(f"start = {start:g} s: expected a time before the end {n * Ts:g} s")
    if abs(amplitude) / Ts > rate_limit:   # also a step at t = 0, from the rest level offset
        raise ParameterError(f"step: a jump of {abs(amplitude):g} in one sample (Ts = {Ts:g} s) "
                             f"is a rate of {abs(amplitude) / Ts:g}/s beyond rate_limit = "
                             f"{rate_limit:g}/s: expected a ramp (ramp(..., amplitude=...))")
    u = np.full(n, offset)
    u[k0:] = offset + amplitude
    lo, hi = sorted((offset, offset + amplitude))
    return _finish("step", u, Ts, "zoh", {"amplitude": amplitude, "offset": offset,
                                          "start": k0 * Ts, "start_sample": k0},
                   lo, hi, limit, rate_limit, name)


def ramp(duration: float, Ts: float, *, slope: float, start: float = 0.0, offset: float = 0.0,
         amplitude: float | None = None, limit: float = math.inf, rate_limit: float = math.inf,
         name: str = "") -> Excitation:
    """``offset + slope (t - start)`` from ``start`` on, optionally saturating.

    With ``amplitude`` the ramp stops at ``offset + sign(slope) amplitude``
    and holds (a rate-limited step).  The rate is ``|slope|``; a ``rate_limit``
    below it raises.

    References
    ----------
    Henriksson 2000, sec. 3.2.
    """
    n, Ts = _grid(duration, Ts)
    slope, offset, start = _real("slope", slope), _real("offset", offset), _real("start", start)
    limit, rate_limit = _limits(limit, rate_limit)
    if abs(slope) > rate_limit:
        raise ParameterError(f"ramp: slope = {slope:g}/s is beyond rate_limit = {rate_limit:g}/s")
    t = np.arange(n) * Ts
    rise = slope * np.maximum(t - start, 0.0)
    if amplitude is not None:
        amplitude = v.positive("amplitude", amplitude)
        rise = np.clip(rise, -amplitude, amplitude)
    u = offset + rise
    lo, hi = float(u.min()), float(u.max())
    return _finish("ramp", u, Ts, "linear", {"slope": slope, "offset": offset, "start": start,
                                             "amplitude": amplitude},
                   lo, hi, limit, rate_limit, name)


def sinusoid(duration: float, Ts: float, *, amplitude: float, frequency: float,
             phase: float = 0.0, offset: float = 0.0, limit: float = math.inf,
             rate_limit: float = math.inf, name: str = "") -> Excitation:
    """``offset + amplitude sin(2 pi frequency t + phase)``, frequency below Nyquist.

    The sampled rate never exceeds ``2 pi frequency amplitude``.

    References
    ----------
    Henriksson 2000, sec. 3.2; Ljung 1999, sec. 13.3.
    """
    n, Ts = _grid(duration, Ts)
    amplitude = v.positive("amplitude", amplitude)
    f = _below_nyquist("frequency", frequency, Ts)
    phase, offset = _real("phase", phase), _real("offset", offset)
    limit, rate_limit = _limits(limit, rate_limit)
    _check_range("sinusoid", offset - amplitude, offset + amplitude, limit)
    u = offset + amplitude * np.sin(2 * math.pi * f * np.arange(n) * Ts + phase)
    return _finish("sinusoid", u, Ts, "linear", {"amplitude": amplitude, "frequency": f,
                                                 "phase": phase, "offset": offset},
                   offset - amplitude, offset + amplitude, limit, rate_limit, name)


def chirp(duration: float, Ts: float, *, amplitude: float, f0: float, f1: float,
          method: Literal["linear", "logarithmic"] = "linear", phase: float = 0.0,
          offset: float = 0.0, limit: float = math.inf, rate_limit: float = math.inf,
          name: str = "") -> Excitation:
    """Swept sine from ``f0`` at t = 0 to ``f1`` at the last sample.

    ``u = offset + amplitude sin(theta(t) + phase)`` with instantaneous
    frequency ``f(t) = f0 + (f1 - f0) t / T`` ('linear') or
    ``f0 (f1 / f0)^(t / T)`` ('logarithmic'), ``T = (N - 1) Ts``; this equals
    :func:`scipy.signal.chirp` with ``phi = phase - 90 deg``.

    References
    ----------
    Ljung 1999, sec. 13.3 (swept sinusoids).
    """
    n, Ts = _grid(duration, Ts)
    amplitude = v.positive("amplitude", amplitude)
    f0, f1 = _below_nyquist("f0", f0, Ts), _below_nyquist("f1", f1, Ts)
    phase, offset = _real("phase", phase), _real("offset", offset)
    limit, rate_limit = _limits(limit, rate_limit)
    _check_range("chirp", offset - amplitude, offset + amplitude, limit)
    t = np.arange(n) * Ts
    T = (n - 1) * Ts
    if method == "linear":
        theta = 2 * math.pi * (f0 * t + 0.5 * (f1 - f0) * t * t / T)
    elif method == "logarithmic":
        if f0 == f1:
            theta = 2 * math.pi * f0 * t
        else:
            r = math.log(f1 / f0)
            theta = 2 * math.pi * f0 * T / r * np.expm1(r * t / T)
    else:
        raise ParameterError(f"method = {method!r}: expected 'linear' or 'logarithmic'")
    u = offset + amplitude * np.sin(theta + phase)
    return _finish("chirp", u, Ts, "linear", {"amplitude": amplitude, "f0": f0, "f1": f1,
                                              "method": method, "phase": phase, "offset": offset},
                   offset - amplitude, offset + amplitude, limit, rate_limit, name)


def multisine(duration: float, Ts: float, *, amplitude: float, f_min: float, f_max: float,
              period: float | None = None, phases: Literal["schroeder", "random", "zero"]
              = "schroeder", seed: Seed = 0, offset: float = 0.0, limit: float = math.inf,
              rate_limit: float = math.inf, name: str = "") -> Excitation:
    """Sum of equal-amplitude cosines at every harmonic of 1/period in [f_min, f_max].

    ``x(t) = sum_k cos(2 pi k t / P + phi_k)`` over the K harmonics k with
    ``f_min <= k / P <= f_max`` (below Nyquist), scaled so that the largest
    sample of ``|x|`` is exactly ``amplitude``, plus ``offset``.  Schroeder's
    phases ``phi_k = -pi k' (k' - 1) / K`` (k' = 1..K) keep the crest factor
    low (about 1.7 instead of sqrt(2K) for equal phases); 'random' phases are
    uniform on [0, 2 pi) from ``seed``.  The signal is periodic with period P
    (default the duration; a whole number of samples) and is repeated (the
    last period possibly cut) to fill the duration: a whole number of periods
    gives a leakage-free spectrum.

    Returns
    -------
    Excitation
        ``hold='linear'``; settings hold ``frequencies``, ``phases``,
        ``period``, ``crest_factor`` ...

    References
    ----------
    Schroeder 1970, eq. (11); Pintelon & Schoukens, *System Identification: A
    Frequency Domain Approach*, 2001, sec. 5.2; Ljung 1999, sec. 13.3.
    """
    n, Ts = _grid(duration, Ts)
    amplitude = v.positive("amplitude", amplitude)
    offset = _real("offset", offset)
    limit, rate_limit = _limits(limit, rate_limit)
    f_min, f_max = v.positive("f_min", f_min), v.positive("f_max", f_max)
    if f_max < f_min:
        raise ParameterError(f"f_max = {f_max:g} Hz < f_min = {f_min:g} Hz: "
                             "expected f_min <= f_max")
    n_p, _ = _grid(n * Ts if period is None else period, Ts)
    P = n_p * Ts
    k_lo = max(1, math.ceil(f_min * P - 1e-9))
    k_hi = min(math.floor(f_max * P + 1e-9), math.ceil(n_p / 2) - 1)
    if k_hi < k_lo:
        raise ParameterError(
            f"multisine: no harmonic of 1/period = {1 / P:g} Hz lies in [{f_min:g}, {f_max:g}] Hz "
            f"below the Nyquist frequency {0.5 / Ts:g} Hz: expected a wider band or a longer "
            "period")
    _check_range("multisine", offset - amplitude, offset + amplitude, limit)
    k = np.arange(k_lo, k_hi + 1)
    K = k.size
    rng, seed_used = _rng(seed)
    if phases == "schroeder":
        j = np.arange(1, K + 1)
        phi = -math.pi * j * (j - 1) / K
    elif phases == "random":
        phi = rng.uniform(0.0, 2 * math.pi, K)
    elif phases == "zero":
        phi = np.zeros(K)
    else:
        raise ParameterError(f"phases = {phases!r}: expected 'schroeder', 'random' or 'zero'")
    tp = np.arange(n_p) * Ts
    x = np.cos(2 * math.pi * np.outer(tp, k / P) + phi).sum(axis=1)
    x *= amplitude / np.max(np.abs(x))
    u = offset + np.resize(x, n)
    settings = {"amplitude": amplitude, "offset": offset, "period": P,
                "frequencies": tuple((k / P).tolist()), "phases": tuple(np.mod(phi, 2 * math.pi)),
                "phase_rule": phases, "seed": seed_used,
                "crest_factor": float(np.max(np.abs(x)) / np.sqrt(np.mean(x * x)))}
    return _finish("multisine", u, Ts, "linear", settings, offset - amplitude,
                   offset + amplitude, limit, rate_limit, name)


# ------------------------------------------------------- open-loop response
def _zoh(A: np.ndarray, B: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold sampling: expm([[A, B], [0, 0]] h) = [[Phi, Gamma], [0, I]]."""
    from scipy.linalg import expm

    n, m = B.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n], M[:n, n:] = A, B
    E = expm(M * h)
    return E[:n, :n], E[:n, n:]


def open_loop_response(model: Any, excitation: Excitation, Ts: float | None = None,
                       noise_std: float = 0.0, seed: Seed = 0, *, x0: Any = None,
                       C: Any = None) -> IODataset:
    """Simulate a linear joint model under a held input, exactly, plus output noise.

    The input ``excitation.u[k]`` holds on ``[k Te, (k+1) Te)`` (Te =
    ``excitation.Ts``, a zero-order hold), so the zero-order-hold sampling of
    ``(A, B)`` is exact: ``x[k+1] = Phi x[k] + Gamma u[k]``, ``y[k] = C x[k] +
    D u[k] + e[k]`` with ``e`` white Gaussian noise of standard deviation
    ``noise_std``.  This is the open-loop torque experiment of the thesis
    (PRBS and step, sec. 4.2): no controller, unlike :func:`forcekit.simulation.simulate`.

    Parameters
    ----------
    model : TwoMassJoint or any object with ``A`` (n, n), ``B`` (n,) or (n, 1), ``C``
        The plant, e.g. :func:`forcekit.models.irb2000_joint1` (eq. (4.7)).
    excitation : Excitation
        The input (Nm for a joint).
    Ts : float, optional
        Output sample time (s), default ``excitation.Ts``.  It must be a whole
        multiple of ``excitation.Ts`` (outputs are then taken every m-th
        input sample) or a whole fraction of it (each input sample holds for
        several output samples).
    noise_std : float
        Standard deviation of the added output noise (output units), >= 0.
    seed : int or numpy.random.Generator
        Random source of the noise.
    x0 : array_like, optional
        Initial state (default at rest at 0).
    C : array_like, shape (n,) or (p, n), optional
        Output rows instead of ``model.C`` (D = 0 then); e.g. ``[0, 1, 0, 0]``
        for the motor velocity of the thesis' step experiment (Fig 4.2).

    Returns
    -------
    IODataset
        ``u`` the held input at the output sample times, ``y`` the outputs;
        named ``tau``/``phi1`` (Nm/rad) for the model's own output, ``y1``...
        for ``C`` rows.

    References
    ----------
    Åström & Wittenmark, *Computer-Controlled Systems*, 3rd ed., 1997,
    sec. 2.3 (zero-order-hold sampling); Henriksson 2000, sec. 4.2.
    """
    from ..models import TwoMassJoint

    if not isinstance(excitation, Excitation):
        raise ParameterError(f"excitation = {excitation!r:.60}: expected an Excitation")
    try:
        A = np.asarray(model.A, dtype=float)
        B = np.asarray(model.B, dtype=float)
    except AttributeError:
        raise ParameterError(f"model = {model!r:.60}: expected a model with A, B and C") from None
    n = A.shape[0]
    if A.shape != (n, n) or B.size != n:
        raise ParameterError(f"model: A {A.shape} and B {B.shape}: expected (n, n) and n entries")
    B = B.reshape(n, 1)
    if C is None:
        Cm = np.asarray(model.C, dtype=float).reshape(-1, n)
        D = np.asarray(getattr(model, "D", 0.0), dtype=float).reshape(-1, 1)
        joint = Cm.shape[0] == 1 and isinstance(model, TwoMassJoint)
        names, units = (("phi1",), ("rad",)) if joint else (("y",), ("",))
    else:
        Cm = v.matrix("C", np.atleast_2d(np.asarray(C, dtype=float)), (None, n))
        D = np.zeros((Cm.shape[0], 1))
        names, units = ("y",), ("",)
    if D.shape[0] != Cm.shape[0]:
        D = np.broadcast_to(D, (Cm.shape[0], 1))
    x = np.zeros(n) if x0 is None else np.array(x0, dtype=float).reshape(-1)
    if x.shape != (n,) or not np.all(np.isfinite(x)):
        raise ParameterError(f"x0 = {np.asarray(x0).tolist()!r}: expected {n} finite states")
    noise_std = v.nonnegative("noise_std", noise_std)
    Te = excitation.Ts
    Ts = Te if Ts is None else v.positive("Ts", Ts)
    up = round(Te / Ts)
    down = round(Ts / Te)
    if down >= 1 and abs(down * Te - Ts) <= _GRID_RTOL * Ts:
        h, u_fine, pick = Te, excitation.u, down
    elif up >= 2 and abs(up * Ts - Te) <= _GRID_RTOL * Te:
        h, u_fine, pick = Ts, np.repeat(excitation.u, up), 1
    else:
        raise SamplingError(f"Ts = {Ts:g} s: expected a whole multiple or a whole fraction of "
                            f"the excitation's sample time {Te:g} s")
    Phi, Gam = _zoh(A, B, h)
    g = Gam[:, 0]
    X = np.empty((u_fine.size, n))
    for k, uk in enumerate(u_fine):
        X[k] = x
        x = Phi @ x + g * uk
    u_out = u_fine[::pick]
    y = X[::pick] @ Cm.T + u_out[:, None] * D[:, 0]
    if noise_std > 0:
        rng, _ = _rng(seed)
        y = y + noise_std * rng.standard_normal(y.shape)
    in_unit = ("Nm",) if isinstance(model, TwoMassJoint) else ("",)
    label = excitation.name or excitation.kind
    return IODataset(u_out, y, Ts, input_names=("tau",), output_names=names,
                     input_units=in_unit, output_units=units,
                     name=f"open-loop response to {label}")
