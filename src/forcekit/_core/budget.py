"""How much a run may record: checked up front, in O(1), before anything is allocated.

A run records every controller sample, so its memory grows with ``duration / Ts``.
A duration such as 1e9 s would otherwise end in a ``MemoryError`` deep inside NumPy
(or in swapping).  The limit is the smaller of

* :data:`MAX_SAMPLES` recorded samples (1e8: about 15 GB for a one-joint run), and
* the memory the operating system reports available (``MemAvailable`` on Linux),
  consulted only when the run needs more than :data:`_CHEAP_BYTES`, so that
  ordinary runs pay nothing for the check.
"""

from __future__ import annotations

import os

from .errors import ParameterError

__all__ = ["MAX_SAMPLES", "check_run_size", "available_memory"]

MAX_SAMPLES = 100_000_000
_CHEAP_BYTES = 256 * 2**20


def available_memory() -> int | None:
    """Bytes of memory available to a new allocation, or None when unknown."""
    try:
        with open("/proc/meminfo", encoding="ascii") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (AttributeError, ValueError, OSError):
        return None


def _size(n_bytes: float) -> str:
    for unit in ("B", "kB", "MB", "GB", "TB", "PB"):
        if n_bytes < 1000 or unit == "PB":
            return f"{n_bytes:.3g} {unit}"
        n_bytes /= 1000
    return f"{n_bytes:.3g} PB"  # pragma: no cover


def check_run_size(duration: float, Ts: float, n_samples: int, *, bytes_per_sample: int,
                   n_steps: int = 0, bytes_per_step: int = 0) -> None:
    """Raise :class:`ParameterError` if a run of ``n_samples`` samples cannot be recorded.

    Parameters
    ----------
    duration, Ts : float
        The run's duration and controller period (s), named in the message.
    n_samples : int
        Controller samples the result would hold.
    bytes_per_sample : int
        Memory per recorded sample (the result and the engine's buffers).
    n_steps, bytes_per_step : int
        Internal steps and their memory (time grids, sampled signals).
    """
    need = n_samples * bytes_per_sample + n_steps * bytes_per_step
    over_cap = n_samples > MAX_SAMPLES
    if not over_cap and need <= _CHEAP_BYTES:
        return
    avail = None if over_cap else available_memory()
    if not over_cap and (avail is None or need <= avail):
        return
    per_sample = bytes_per_sample + (n_steps / n_samples) * bytes_per_step
    limit = MAX_SAMPLES if avail is None else min(MAX_SAMPLES, int(avail / per_sample))
    why = (f"the limit of {MAX_SAMPLES:,} samples" if limit == MAX_SAMPLES else
           f"the {_size(avail)} of memory available (limit {limit:,} samples)")
    raise ParameterError(
        f"duration = {duration:g} s: at Ts = {Ts:g} s the run would record {n_samples:,} samples "
        f"(about {_size(need)}), over {why}: expected a duration <= {limit * Ts:.6g} s, "
        "a longer Ts, or the run split into parts")
