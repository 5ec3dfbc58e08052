"""Preparing input-output data sets: gaps, detrending, decimation, filtering, windows.

The bodies of the :class:`~forcekit.identification.IODataset` methods
``from_arrays`` (time stamps checked for uniform sampling, gaps repaired by
``nan_policy``), ``detrend``, ``decimate``, ``lowpass`` and ``window``; those
methods carry the parameters and delegate here.  Each returns a new data set.

The ARMAX preprocessing of Henriksson (2000), Appendix B.1, is
:func:`appendix_b1_split`; with the 1-based MATLAB ranges written as Python
slices it reads::

    u(i*2), i = 1..2500          ->  decimate(2, antialias=False, offset=1), window(0, 2500)
    z = dtrend(z); z = dtrend(z,1)  ->  detrend("constant").detrend("linear")
    zi = z(300:1400,:)           ->  window(299, 1400)      (1101 samples)
    zv = z(1401:2500,:)          ->  window(1400, 2500)     (1100 samples)

A MATLAB range ``a:b`` (1-based, both ends included) is the Python slice
``a - 1 : b``.

References
----------
D. Henriksson, *Observer-based Impedance Control in Robotics*, MSc thesis,
Lund Institute of Technology, 2000, sec. 4.2-4.3 and Appendix B.1.
L. Ljung, *System Identification: Theory for the User*, 2nd ed., Prentice
Hall, 1999, sec. 14.1 (pre-filtering, detrending and decimation of data).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any, Literal

import numpy as np

from .._core.errors import ParameterError, SamplingError

if TYPE_CHECKING:
    from ._data import IODataset

__all__ = ["NanPolicy", "from_arrays", "appendix_b1_split", "detrend", "decimate", "lowpass",
           "window"]

NanPolicy = Literal["raise", "interpolate", "drop"]
_NAN_POLICIES = ("raise", "interpolate", "drop")
_IIR_MAX_Q = 13                       # scipy.signal.decimate: chain IIR stages beyond 13


# ------------------------------------------------------- arrays and gaps
def from_arrays(cls: type[IODataset], u: Any, y: Any, Ts: float | None, *, t: Any,
                nan_policy: NanPolicy, time_tol: float, input_names: Any, output_names: Any,
                input_units: Any, output_units: Any, name: str) -> IODataset:
    """Body of :meth:`IODataset.from_arrays` (parameters and errors there)."""
    from ._data import _channels   # here, not at the top: _data imports this module

    if nan_policy not in _NAN_POLICIES:
        raise ParameterError(f"nan_policy = {nan_policy!r}: expected one of {_NAN_POLICIES}")
    U = np.array(_channels("u", u))
    Y = np.array(_channels("y", y))
    if U.shape[0] != Y.shape[0]:
        raise ParameterError(f"u has {U.shape[0]} samples and y has {Y.shape[0]}: "
                             "expected the same number of samples")
    T = None
    if t is not None:
        T = np.array(t, dtype=float).reshape(-1)
        if T.shape[0] != U.shape[0]:
            raise ParameterError(f"t has {T.shape[0]} samples and u, y have {U.shape[0]}: "
                                 "expected one time stamp per sample")
    if nan_policy == "drop":
        U, Y, T = _drop_edges(U, Y, T)
    elif nan_policy == "interpolate":
        if T is not None and not np.all(np.isfinite(T)):
            raise ParameterError("t: expected finite time stamps to interpolate along")
        U, Y = (_interpolate(label, arr) for label, arr in (("u", U), ("y", Y)))
    if T is not None:
        Ts = _uniform_ts(T, Ts, time_tol)
    elif Ts is None:
        raise SamplingError("Ts = None and t = None: expected a sample time or time stamps")
    kw = {k: val for k, val in (("input_names", input_names), ("output_names", output_names),
                                ("input_units", input_units), ("output_units", output_units))
          if val is not None}
    return cls(U, Y, Ts, name=name, **kw)


def _uniform_ts(t: np.ndarray, Ts: float | None, tol: float) -> float:
    if not np.all(np.isfinite(t)):
        i = int(np.flatnonzero(~np.isfinite(t))[0])
        raise SamplingError(f"t[{i}] = {t[i]}: expected finite time stamps")
    n = t.size
    if n < 2:
        raise ParameterError(f"N = {n} samples: expected N >= 2")
    steps = np.diff(t)
    if np.any(steps <= 0):
        i = int(np.flatnonzero(steps <= 0)[0])
        raise SamplingError(f"t[{i + 1}] = {t[i + 1]!r} <= t[{i}] = {t[i]!r}: expected strictly "
                            "increasing time stamps")
    fit = (t[-1] - t[0]) / (n - 1)
    dev = np.abs(t - (t[0] + np.arange(n) * fit))
    k = int(np.argmax(dev))
    if dev[k] > tol * fit:
        raise SamplingError(
            f"t: time stamps are not uniform: the worst deviation from a uniform grid of "
            f"Ts = {fit:.6g} s is {dev[k]:.3g} s ({dev[k] / fit:.3g} Ts) at index {k} "
            f"(t = {t[k]:.9g} s); tolerance {tol:g} Ts (time_tol)")
    fit = float(f"{fit:.12g}")
    if Ts is not None:
        if isinstance(Ts, bool) or not isinstance(Ts, (int, float, np.number)) \
                or not math.isfinite(Ts) or Ts <= 0:
            raise SamplingError(f"Ts = {Ts!r}: expected a finite sample time > 0 (s)")
        if abs(Ts - fit) > tol * fit:
            raise SamplingError(f"Ts = {Ts!r} s disagrees with the time stamps' {fit:.9g} s")
    return fit


def _drop_edges(U: np.ndarray, Y: np.ndarray, T: np.ndarray | None):
    good = np.all(np.isfinite(U), axis=1) & np.all(np.isfinite(Y), axis=1)
    if T is not None:
        good &= np.isfinite(T)
    if not good.any():
        raise ParameterError("nan_policy='drop': no sample has finite values in every channel")
    first, last = int(np.argmax(good)), int(good.size - np.argmax(good[::-1]))
    inner = ~good[first:last]
    if inner.any():
        i = first + int(np.argmax(inner))
        raise ParameterError(
            f"nan_policy='drop': sample {i} is non-finite inside the record; dropping it would "
            "make the sampling non-uniform: expected nan_policy='interpolate' (or repair the data)")
    sl = slice(first, last)
    return U[sl], Y[sl], None if T is None else T[sl]


def _interpolate(label: str, arr: np.ndarray) -> np.ndarray:
    out = arr.copy()
    k = np.arange(arr.shape[0])
    for j in range(arr.shape[1]):
        ok = np.isfinite(arr[:, j])
        if not ok.any():
            raise ParameterError(f"{label}[:, {j}]: no finite sample to interpolate from")
        if not ok.all():
            out[~ok, j] = np.interp(k[~ok], k[ok], arr[ok, j])
    return out


# ------------------------------------------------------------ preparation
def detrend(data: IODataset, kind: Literal["constant", "linear"]) -> IODataset:
    """Body of :meth:`IODataset.detrend`."""
    from scipy.signal import detrend as scipy_detrend

    if kind not in ("constant", "linear"):
        raise ParameterError(f"kind = {kind!r}: expected 'constant' or 'linear'")
    return data._derive(scipy_detrend(data.u, axis=0, type=kind),
                        scipy_detrend(data.y, axis=0, type=kind))


def decimate(data: IODataset, q: int, *, antialias: bool, offset: int) -> IODataset:
    """Body of :meth:`IODataset.decimate` (parameters there)."""
    if isinstance(q, bool) or not isinstance(q, (int, np.integer)) or q < 1:
        raise ParameterError(f"q = {q!r}: expected an integer down-sampling factor >= 1")
    if isinstance(offset, bool) or not isinstance(offset, (int, np.integer)) \
            or not 0 <= offset < q:
        raise ParameterError(f"offset = {offset!r}: expected an integer in [0, {q - 1}]")
    q, offset = int(q), int(offset)
    if q == 1:
        return data
    if antialias:
        if q > _IIR_MAX_Q:
            raise ParameterError(f"q = {q}: expected q <= {_IIR_MAX_Q} for the anti-aliasing "
                                 "filter; decimate in stages (e.g. .decimate(5).decimate(4))")
        from scipy.signal import cheby1, sosfiltfilt

        sos = cheby1(8, 0.05, 0.8 / q, output="sos")   # as scipy.signal.decimate
        try:
            u, y = (sosfiltfilt(sos, x, axis=0) for x in (data.u, data.y))
        except ValueError as exc:
            raise ParameterError(f"decimate({q}): N = {data.N} samples are too few for the "
                                 f"anti-aliasing filter ({exc})") from None
    else:
        u, y = data.u, data.y
    sl = slice(offset, None, q)
    if len(range(*sl.indices(data.N))) < 2:
        raise ParameterError(f"decimate({q}, offset={offset}): N = {data.N} samples leave "
                             "fewer than 2")
    return data._derive(u[sl], y[sl], q * data.Ts)


def lowpass(data: IODataset, cutoff_hz: float, order: int) -> IODataset:
    """Body of :meth:`IODataset.lowpass` (parameters there)."""
    from scipy.signal import butter, sosfiltfilt

    nyq = 0.5 / data.Ts
    if isinstance(cutoff_hz, bool) or not isinstance(cutoff_hz, (int, float, np.number)) \
            or not 0 < cutoff_hz < nyq:
        raise ParameterError(f"cutoff_hz = {cutoff_hz!r}: expected 0 < cutoff < the Nyquist "
                             f"frequency {nyq:g} Hz")
    if isinstance(order, bool) or not isinstance(order, (int, np.integer)) or order < 1:
        raise ParameterError(f"order = {order!r}: expected an integer >= 1")
    sos = butter(int(order), float(cutoff_hz), fs=1.0 / data.Ts, output="sos")
    try:
        u, y = (sosfiltfilt(sos, x, axis=0) for x in (data.u, data.y))
    except ValueError as exc:
        raise ParameterError(f"lowpass: N = {data.N} samples are too few for an order-{order} "
                             f"forward-backward filter ({exc})") from None
    return data._derive(u, y)


def window(data: IODataset, start: int | None, stop: int | None) -> IODataset:
    """Body of :meth:`IODataset.window`."""
    for label, idx in (("start", start), ("stop", stop)):
        if idx is not None and (isinstance(idx, bool)
                                or not isinstance(idx, (int, np.integer))):
            raise ParameterError(f"{label} = {idx!r}: expected an integer sample index or None")
    sl = slice(start, stop)
    n = len(range(*sl.indices(data.N)))
    if n < 2:
        raise ParameterError(f"window({start}, {stop}) of N = {data.N} samples holds {n}: "
                             "expected at least 2")
    return data._derive(data.u[sl], data.y[sl])


def appendix_b1_split(data: IODataset, *, antialias: bool = False) -> tuple[IODataset, IODataset]:
    """The ARMAX data preparation of Henriksson 2000, Appendix B.1.

    From a record sampled at 5 ms with at least 5000 samples: keep samples
    2, 4, ..., 5000 (1-based; ``decimate(2, offset=1)``, h = 10 ms), remove
    the mean and then the linear trend of the 2500 samples, and return the
    estimation part ``z(300:1400)`` = ``window(299, 1400)`` and the validation
    part ``z(1401:2500)`` = ``window(1400, 2500)``.

    Parameters
    ----------
    data : IODataset
        The PRBS experiment at Ts = 5 ms (thesis sec. 4.2, Fig 4.3).
    antialias : bool
        False (default) picks samples as the thesis' MATLAB loop did; True
        filters first (see :meth:`IODataset.decimate`).

    Returns
    -------
    (IODataset, IODataset)
        Estimation (1101 samples) and validation (1100 samples) data at 10 ms.

    References
    ----------
    Henriksson 2000, Appendix B.1 (``unew(i)=u(i*2)``, ``dtrend``,
    ``zi=z(300:1400,:)``, ``zv=z(1401:2500,:)``).
    """
    from ._data import IODataset   # here, not at the top: _data imports this module

    if not isinstance(data, IODataset):
        raise ParameterError(f"data = {data!r:.60}: expected an IODataset")
    if not math.isclose(data.Ts, 0.005, rel_tol=1e-6):
        raise SamplingError(f"data.Ts = {data.Ts:g} s: expected 0.005 s (the thesis' 5 ms "
                            "sampling, down-sampled by 2 to 10 ms)")
    if data.N < 5000:
        raise ParameterError(f"data.N = {data.N}: expected at least 5000 samples (25 s at 5 ms)")
    z = data.decimate(2, antialias=antialias, offset=1).window(0, 2500)
    z = z.detrend("constant").detrend("linear")
    return z.window(299, 1400), z.window(1400, 2500)
