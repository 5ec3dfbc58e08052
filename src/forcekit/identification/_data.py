"""Input-output data sets: the sampled record as a checked, frozen value.

An :class:`IODataset` is a frozen value holding uniformly sampled input and
output channels, ``u`` of shape (N, nu) and ``y`` of shape (N, ny), and the
sample time ``Ts``.  It is loaded from CSV, Parquet, MATLAB ``.mat`` or plain
whitespace text files, and preprocessed by methods that return new data sets
(remove mean or trend, anti-aliased decimation, zero-phase low-pass filtering,
windows and an estimation/validation split).

This module holds the value and its checks; the methods keep their
signatures and docstrings here and delegate the work: the file readers and
writers to :mod:`forcekit.identification._data_files`, ``from_arrays`` and the
preparation to :mod:`forcekit.identification._data_prep`, which also holds the
thesis' ARMAX preparation :func:`~forcekit.identification.appendix_b1_split`
(Appendix B.1).

References
----------
D. Henriksson, *Observer-based Impedance Control in Robotics*, MSc thesis,
Lund Institute of Technology, 2000, sec. 4.2-4.3 and Appendix B.1.
L. Ljung, *System Identification: Theory for the User*, 2nd ed., Prentice
Hall, 1999, sec. 14.1 (pre-filtering, detrending and decimation of data).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np

from .._core.errors import ParameterError, SamplingError
from . import _data_files, _data_prep
from ._data_prep import NanPolicy

__all__ = ["IODataset"]


def _channels(owner: str, value: Any) -> np.ndarray:
    """A read-only float (N, n) copy of ``value``; a 1-D array becomes one column."""
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise ParameterError(f"{owner} = {value!r:.80}: expected a numeric array") from None
    if arr.ndim == 1:
        arr = arr.reshape(-1, 1)
    if arr.ndim != 2 or arr.shape[1] == 0:
        raise ParameterError(f"{owner}: array of shape {arr.shape}: expected (N,) or (N, channels)")
    arr.setflags(write=False)
    return arr


def _labels(owner: str, value: Any, n: int, default: tuple[str, ...], stem: str) -> tuple[str, ...]:
    """Channel labels as a tuple of n str; the class default expands to n entries."""
    if isinstance(value, str):
        value = (value,)
    try:
        labels = tuple(value)
    except TypeError:
        raise ParameterError(f"{owner} = {value!r}: expected a sequence of str") from None
    if labels == default and n != len(default):
        labels = tuple(f"{stem}{i + 1}" for i in range(n)) if stem else ("",) * n
    if len(labels) != n or not all(isinstance(s, str) for s in labels):
        raise ParameterError(f"{owner} = {labels!r}: expected {n} str (one per channel)")
    return labels


def _first_nonfinite(arr: np.ndarray) -> tuple[int, int] | None:
    bad = ~np.isfinite(arr)
    if not bad.any():
        return None
    i, j = np.argwhere(bad)[0]
    return int(i), int(j)


@dataclass(frozen=True, eq=False, repr=False)
class IODataset:
    """Uniformly sampled input-output data of an experiment.

    Parameters
    ----------
    u : array_like, shape (N, nu) or (N,)
        Input samples (a 1-D array is one channel).  Stored read-only.
    y : array_like, shape (N, ny) or (N,)
        Output samples, same N.  Stored read-only.
    Ts : float
        Sample time (s), > 0.
    input_names, output_names : tuple of str
        One label per channel; the defaults ``("u",)``/``("y",)`` expand to
        ``u1, u2, ...`` for several channels.
    input_units, output_units : tuple of str
        Units per channel ("Nm", "rad", ...).
    name : str
        Free text describing the experiment.

    Raises
    ------
    ParameterError
        Shapes that are not (N,) or (N, n), different N, N < 2, a non-finite
        sample (the message names the first one; see :meth:`from_arrays` and
        its ``nan_policy`` for data with gaps) or labels that do not match.
    SamplingError
        Ts not a finite number > 0 (a :class:`ParameterError` too).

    Notes
    -----
    Sample k is taken at time ``k * Ts`` (:attr:`t` starts at 0 whatever the
    source file's first time stamp was).  Methods never modify a data set:
    they return a new one.  Equality is identity (``eq=False``): compare the
    arrays to compare data.
    """

    u: np.ndarray
    y: np.ndarray
    Ts: float
    input_names: tuple[str, ...] = ("u",)
    output_names: tuple[str, ...] = ("y",)
    input_units: tuple[str, ...] = ("",)
    output_units: tuple[str, ...] = ("",)
    name: str = ""

    def __post_init__(self) -> None:
        u = _channels("IODataset.u", self.u)
        y = _channels("IODataset.y", self.y)
        if u.shape[0] != y.shape[0]:
            raise ParameterError(
                f"IODataset: u has {u.shape[0]} samples and y has {y.shape[0]}: "
                "expected the same number of samples")
        if u.shape[0] < 2:
            raise ParameterError(f"IODataset: N = {u.shape[0]} samples: expected N >= 2")
        for label, arr in (("u", u), ("y", y)):
            bad = _first_nonfinite(arr)
            if bad is not None:
                i, j = bad
                raise ParameterError(
                    f"IODataset.{label}[{i}, {j}] = {arr[i, j]}: expected finite samples "
                    f"(first non-finite sample at index {i}, t = {i * self._ts_or_nan():g} s; "
                    "IODataset.from_arrays(..., nan_policy='interpolate' or 'drop') repairs gaps)")
        Ts = self.Ts
        if isinstance(Ts, bool) or not isinstance(Ts, (int, float, np.integer, np.floating)) \
                or not math.isfinite(Ts) or Ts <= 0:
            raise SamplingError(f"IODataset.Ts = {Ts!r}: expected a finite sample time > 0 (s)")
        object.__setattr__(self, "u", u)
        object.__setattr__(self, "y", y)
        object.__setattr__(self, "Ts", float(Ts))
        nu, ny = u.shape[1], y.shape[1]
        fields = {"input_names": (nu, ("u",), "u"), "output_names": (ny, ("y",), "y"),
                  "input_units": (nu, ("",), ""), "output_units": (ny, ("",), "")}
        for f, (n, default, stem) in fields.items():
            labels = _labels(f"IODataset.{f}", getattr(self, f), n, default, stem)
            object.__setattr__(self, f, labels)
        if not isinstance(self.name, str):
            raise ParameterError(f"IODataset.name = {self.name!r}: expected a str")

    def _ts_or_nan(self) -> float:
        try:
            return float(self.Ts)
        except (TypeError, ValueError):
            return math.nan

    # ------------------------------------------------------------------ views
    @property
    def N(self) -> int:
        """Number of samples."""
        return int(self.u.shape[0])

    @property
    def nu(self) -> int:
        """Number of input channels."""
        return int(self.u.shape[1])

    @property
    def ny(self) -> int:
        """Number of output channels."""
        return int(self.y.shape[1])

    @property
    def t(self) -> np.ndarray:
        """Sample times ``k * Ts`` (s), k = 0..N-1, starting at 0."""
        return np.arange(self.N) * self.Ts

    @property
    def duration(self) -> float:
        """``N * Ts`` (s): the time covered when each sample holds for one period."""
        return self.N * self.Ts

    def __len__(self) -> int:
        return self.N

    def __repr__(self) -> str:
        label = f" {self.name!r}" if self.name else ""
        return (f"<IODataset{label}: N={self.N}, Ts={self.Ts:g} s, "
                f"inputs={list(self.input_names)}, outputs={list(self.output_names)}>")

    def _derive(self, u: np.ndarray, y: np.ndarray, Ts: float | None = None) -> IODataset:
        return dataclasses.replace(self, u=u, y=y, Ts=self.Ts if Ts is None else Ts)

    # ------------------------------------------------------------ constructors
    @classmethod
    def from_arrays(cls, u: Any, y: Any, Ts: float | None = None, *, t: Any = None,
                    nan_policy: NanPolicy = "raise", time_tol: float = 1e-3,
                    input_names: Sequence[str] | str | None = None,
                    output_names: Sequence[str] | str | None = None,
                    input_units: Sequence[str] | str | None = None,
                    output_units: Sequence[str] | str | None = None,
                    name: str = "") -> IODataset:
        """Build a data set from arrays, with optional time stamps and gap repair.

        Parameters
        ----------
        u, y : array_like, shape (N,) or (N, n)
            Input and output samples.
        Ts : float, optional
            Sample time (s).  Required without ``t``; with ``t`` it must agree
            with the time stamps to ``time_tol``.
        t : array_like, shape (N,), optional
            Time stamps (s).  They must be finite, increasing and uniform: no
            stamp may deviate from the straight line through the first and
            last by more than ``time_tol * Ts``.  Ts is then
            ``(t[-1] - t[0]) / (N - 1)`` rounded to 12 significant digits.
        nan_policy : {'raise', 'interpolate', 'drop'}
            What to do with non-finite (NaN or inf) samples: 'raise' names the
            first one; 'interpolate' fills each channel's gaps linearly in time
            (leading or trailing gaps take the nearest finite value); 'drop'
            removes rows with a non-finite sample at the start or the end of
            the record only -- dropping rows inside would break the uniform
            sampling, so an interior gap still raises (use 'interpolate').
        time_tol : float
            Tolerated time-stamp jitter as a fraction of Ts (default 1e-3).
        input_names, output_names, input_units, output_units, name
            Labels as in :class:`IODataset` (default: the class defaults).

        Returns
        -------
        IODataset

        Raises
        ------
        ParameterError
            Different lengths, a non-finite sample under ``nan_policy='raise'``
            (or an interior one under 'drop'), a channel with no finite sample.
        SamplingError
            Ts <= 0, neither Ts nor t, non-uniform or non-increasing time
            stamps (the message gives the worst deviation and where), or Ts
            and t that disagree.
        """
        return _data_prep.from_arrays(
            cls, u, y, Ts, t=t, nan_policy=nan_policy, time_tol=time_tol,
            input_names=input_names, output_names=output_names, input_units=input_units,
            output_units=output_units, name=name)

    @classmethod
    def from_csv(cls, path: str | Path, *, input: str | Sequence[str] | None = None,
                 output: str | Sequence[str] | None = None, time: str | None = None,
                 Ts: float | None = None, input_scale: float | Sequence[float] = 1.0,
                 **kwargs: Any) -> IODataset:
        """Load named columns of a CSV file (a header row, then numbers).

        Lines starting with ``#`` are comments; an empty cell is NaN (see
        ``nan_policy``).  A file written by :meth:`to_csv` carries its labels,
        Ts and column roles in a comment, so ``input``/``output`` may be
        omitted for it.

        Parameters
        ----------
        path : path-like
        input, output : str or list of str
            Column names of the input and output channels.
        time : str, optional
            Column of time stamps (s); Ts is then taken from it.
        Ts : float, optional
            Sample time (s) when there is no time column.
        input_scale : float or sequence of float
            Factor(s) applied to the input columns (e.g. a drive gain).
        **kwargs
            ``nan_policy``, ``time_tol`` and labels, passed to :meth:`from_arrays`.

        Raises
        ------
        ScenarioError
            A missing or unreadable file, no header, a named column that is
            absent (the message lists the columns present), a cell that is not
            a number (row and column named).
        ParameterError, SamplingError
            Bad data, as in :meth:`from_arrays`.
        """
        return _data_files.read_csv(cls, path, input=input, output=output, time=time, Ts=Ts,
                                    input_scale=input_scale, kwargs=kwargs)

    @classmethod
    def from_parquet(cls, path: str | Path, *, input: str | Sequence[str] | None = None,
                     output: str | Sequence[str] | None = None, time: str | None = None,
                     Ts: float | None = None, input_scale: float | Sequence[float] = 1.0,
                     **kwargs: Any) -> IODataset:
        """Load named columns of a Parquet file (read with pyarrow).

        Parameters and errors as in :meth:`from_csv`; a file written by
        :meth:`to_parquet` keeps its labels, units and Ts in the schema metadata.
        """
        return _data_files.read_parquet(cls, path, input=input, output=output, time=time,
                                        Ts=Ts, input_scale=input_scale, kwargs=kwargs)

    @classmethod
    def from_mat(cls, path: str | Path, *, input: str | Sequence[str],
                 output: str | Sequence[str], time: str | None = None, Ts: float | None = None,
                 input_scale: float | str | Sequence[float | str] = 1.0,
                 **kwargs: Any) -> IODataset:
        """Load variables of a MATLAB ``.mat`` file (v4 to v7, scipy.io.loadmat).

        Each named variable must be a numeric vector (row or column) of N
        samples.  ``input_scale`` may name a scalar variable of the file.

        Examples
        --------
        The EMPS benchmark (Janot et al. 2019): the force is the controller
        output ``vir`` (V) times the drive gain ``gtau`` (N/V)::

            data = IODataset.from_mat("DATA_EMPS.mat", input="vir", output="qm",
                                      time="t", input_scale="gtau",
                                      input_names=("force",), input_units=("N",),
                                      output_units=("m",))

        Raises
        ------
        ScenarioError
            A missing file, a file that is not a .mat file (or a v7.3/HDF5
            one), a variable that is absent (the message lists those present),
            not numeric, or (for a scale) not a scalar.
        ParameterError, SamplingError
            Bad data, as in :meth:`from_arrays`.
        """
        return _data_files.read_mat(cls, path, input=input, output=output, time=time, Ts=Ts,
                                    input_scale=input_scale, kwargs=kwargs)

    @classmethod
    def from_text(cls, path: str | Path, *, columns: tuple[int | Sequence[int], int | Sequence[int]]
                  = (0, 1), Ts: float | None = None, time: int | None = None,
                  input_scale: float | Sequence[float] = 1.0, **kwargs: Any) -> IODataset:
        """Load a plain text table of numbers (whitespace or comma separated).

        Lines starting with ``#`` or ``%`` are comments.  Column indices are
        0-based.

        Parameters
        ----------
        path : path-like
        columns : (input, output)
            Column index (or indices) of the input and of the output channels.
        Ts : float, optional
            Sample time (s); required without a ``time`` column.
        time : int, optional
            Column of time stamps (s).
        input_scale : float or sequence of float
            Factor(s) applied to the input columns.
        **kwargs
            ``nan_policy``, ``time_tol`` and labels, passed to :meth:`from_arrays`.

        Examples
        --------
        DaISy 96-009, the flexible robot arm: 1024 rows of reaction torque
        (input) and arm acceleration (output); the file does not give Ts::

            data = IODataset.from_text("robot_arm.dat", columns=(0, 1), Ts=1.0)

        Raises
        ------
        ScenarioError
            A missing file, text that is not a table of numbers, a column
            index beyond the table.
        ParameterError, SamplingError
            Bad data, as in :meth:`from_arrays`.
        """
        return _data_files.read_text(cls, path, columns=columns, Ts=Ts, time=time,
                                     input_scale=input_scale, kwargs=kwargs)

    # ---------------------------------------------------------- preprocessing
    def detrend(self, kind: Literal["constant", "linear"] = "constant") -> IODataset:
        """Remove each channel's mean ('constant') or least-squares line ('linear').

        MATLAB's ``dtrend(z)`` and ``dtrend(z, 1)`` (Henriksson 2000, App. B.1);
        computed with :func:`scipy.signal.detrend` along time.
        """
        return _data_prep.detrend(self, kind)

    def decimate(self, q: int, *, antialias: bool = True, offset: int = 0) -> IODataset:
        """Keep every q-th sample, after a zero-phase anti-aliasing filter.

        Parameters
        ----------
        q : int
            Down-sampling factor >= 1; the new sample time is ``q * Ts``.  With
            the filter q <= 13 (chain calls for more: ``decimate(5).decimate(4)``).
        antialias : bool
            Filter first (default) as :func:`scipy.signal.decimate` does: an
            order-8 Chebyshev type I low-pass at 0.8 of the new Nyquist
            frequency, run forward and backward (zero phase).  ``False`` only
            picks samples, as the thesis' loop ``unew(i) = u(i*2)`` did.
        offset : int
            Index of the first kept sample, 0 <= offset < q.  ``offset=0`` with
            the filter equals ``scipy.signal.decimate(x, q, axis=0)``;
            ``decimate(2, antialias=False, offset=1)`` is MATLAB's ``u(2:2:end)``.

        References
        ----------
        Ljung 1999, sec. 13.7 and 14.1 (decimation after anti-alias filtering).
        """
        return _data_prep.decimate(self, q, antialias=antialias, offset=offset)

    def lowpass(self, cutoff_hz: float, order: int = 4) -> IODataset:
        """Zero-phase Butterworth low-pass of every channel (forward-backward).

        The magnitude response is the square of the order-``order`` Butterworth
        filter's (-6 dB at ``cutoff_hz``), with no phase shift: the usual
        pre-filter of IDIM-LS (Janot et al. 2019) and of Ljung 1999, sec. 14.1.

        Parameters
        ----------
        cutoff_hz : float
            Cut-off frequency (Hz), 0 < cutoff_hz < 1/(2 Ts).
        order : int
            Filter order >= 1.
        """
        return _data_prep.lowpass(self, cutoff_hz, order)

    def window(self, start: int | None = None, stop: int | None = None) -> IODataset:
        """Samples ``start:stop`` (0-based, stop excluded, negative from the end).

        The result's time starts again at 0.  A 1-based MATLAB range ``a:b``
        is ``window(a - 1, b)``; e.g. the thesis' estimation data ``z(300:1400)``
        is ``window(299, 1400)``.
        """
        return _data_prep.window(self, start, stop)

    def split(self, at: int) -> tuple[IODataset, IODataset]:
        """``(window(None, at), window(at, None))``: estimation and validation parts."""
        return self.window(None, at), self.window(at, None)

    # ------------------------------------------------------------------ output
    def to_csv(self, path: str | Path, *, time_column: str = "t") -> Path:
        """Write the data set as CSV (atomically): time, inputs, outputs.

        Numbers are written with 17 significant digits (exact round trip);
        labels, units and Ts go into a leading ``#`` comment read back by
        :meth:`from_csv`.
        """
        return _data_files.write_csv(self, path, time_column=time_column)

    def to_parquet(self, path: str | Path, *, time_column: str = "t") -> Path:
        """Write the data set as Parquet (atomically); labels, units, Ts in the metadata."""
        return _data_files.write_parquet(self, path, time_column=time_column)

    def to_mat(self, path: str | Path, *, time_column: str = "t") -> Path:
        """Write the data set as a MATLAB v5 ``.mat`` file (atomically).

        One column-vector variable per channel, the time and a scalar ``Ts``.
        """
        return _data_files.write_mat(self, path, time_column=time_column)
