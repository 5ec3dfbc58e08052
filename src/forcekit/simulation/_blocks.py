"""The batch engine's fast path: rows in blocks, the time loop outside, the rows inside.

:func:`run_blocks` runs what :func:`._kernel.run_batch` runs, for the common sweep:
the PI impedance law (5.4) without prefilter or true velocity, ideal sensors, no
friction, constant surface and external force and reference, no recording.  Each
block of :data:`BLOCK` rows lives in one flat array, field after field
(structure of arrays, the field offsets compile-time constants), so that the
compiler can prove the fields apart and vectorise the loop over the rows: the
contact force, the sensors, the law (:func:`forcekit.control.kernels.impedance_pi`),
the mode, the exact step (both modes' matrices gathered per row once, the
row's mode picked by a select, not a branch) and the contact guard at its end.
A row whose guard changes sign inside the internal step is then taken through
the scalar event code (:func:`._hybrid.resolve_step`), alone; a row that
diverges or chatters stops there, as in the general loop.  The blocks run in
parallel (``prange``).

Every row does the same floating-point operations in the same order as in the
general loop (no fast-math), so the results are the same bit for bit
(``tests/simulation/test_batch_blocks.py``).
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from .._core.jit import twin
from ..control.kernels import filtered_derivative, impedance_pi
from ..models.kernels import contact_force, contact_guard, force_filter, quantise
from . import _hybrid
from ._hybrid import CHATTER, DIVERGED, OK

__all__ = ["BLOCK", "run_blocks"]

#: Rows per block (a multiple of the vector width; ~22 KiB of fields, in the L1 cache).
BLOCK = 32
_N = 4                          # plant states (the two-mass joint)
_R = 3                          # held inputs [u, contact surface term, F_ext]
# field offsets (in rows of BLOCK) of the block's flat array
_X = 0                          # state, 4 fields
_XE = 4                         # the step's end state, 4
_U = 8                          # torque command
_INT, _XF, _EP = 9, 10, 11      # the law's state: integrator, derivative filter, previous error
_FF = 12                        # the force sensor's filter state
_FMAX = 13                      # largest force so far
_BAD = 14                       # 1.0 where the state left the divergence limit
_HIT = 15                       # 1.0 where the contact guard changed sign in the step
_LAW = 16                       # the law's 10 parameters (impedance_columns' order)
_KC, _CC, _COK, _LOC = 26, 27, 28, 29   # contact: k, damping, damping/k, located (1.0/0.0)
_XC, _XCD, _W1 = 30, 31, 32     # surface, its velocity, the contact's input -(k xc + c xc')
_LIVE = 33                      # 1.0 while the row runs (0.0: failed, or a padding lane)
_PHI = 34                       # Phi[mode, i, j]: 2 x 4 x 4 fields
_GAM = _PHI + 2 * _N * _N       # Gam[mode, i, j]: 2 x 4 x 3 fields
_FIELDS = _GAM + 2 * _N * _R

_resolve_step = twin(_hybrid.resolve_step)


@njit(cache=True, nogil=True, inline="always")
def _f(field, r):
    """Index of row r of a field in the block's flat array."""
    return field * BLOCK + r


@njit(cache=True, nogil=True, inline="always")
def _pick(mode1, a, b):
    """b in mode 1, else a (both loaded before: a select, which vectorises)."""
    return b if mode1 else a


@njit(cache=True, nogil=True, inline="always")
def _any(L, field):
    """Whether a row of the block has the flag ``field`` set (a loop of its own: a reduction
    inside the rows' loop would keep the compiler from vectorising it)."""
    for r in range(BLOCK):
        if L[_f(field, r)] != 0.0:
            return True
    return False


@njit(cache=True, nogil=True)
def _gather(L, b0, cnt, Phi, Gam, which, x0, cpar, xc_a, xcd_a, law, law_s):
    """Fill block rows 0..cnt-1 from rows b0.. (the rest repeat the last row: lanes never read)."""
    for r in range(BLOCK):
        i = b0 + min(r, cnt - 1)
        u = which[i]
        for k in range(_N):
            L[_f(_X + k, r)] = x0[i, k]
        L[_f(_U, r)] = 0.0
        L[_f(_INT, r)] = law_s[0, i]
        L[_f(_XF, r)] = law_s[1, i]
        L[_f(_EP, r)] = law_s[2, i]
        L[_f(_FF, r)] = 0.0
        L[_f(_FMAX, r)] = 0.0
        for k in range(10):
            L[_f(_LAW + k, r)] = law[k, i]
        k_c, c_c = cpar[i, 0], cpar[i, 1]
        xc, xcd = xc_a[i, 0], xcd_a[i, 0]
        L[_f(_KC, r)] = k_c
        L[_f(_CC, r)] = c_c
        L[_f(_COK, r)] = c_c / k_c
        L[_f(_LOC, r)] = 1.0 if cpar[i, 2] != 0.0 else 0.0
        L[_f(_XC, r)] = xc
        L[_f(_XCD, r)] = xcd
        L[_f(_W1, r)] = -(k_c * xc + c_c * xcd)
        L[_f(_LIVE, r)] = 1.0 if r < cnt else 0.0
        for m in range(2):
            for a in range(_N):
                for c in range(_N):
                    L[_f(_PHI + (m * _N + a) * _N + c, r)] = Phi[u, m, a, c]
                for c in range(_R):
                    L[_f(_GAM + (m * _N + a) * _R + c, r)] = Gam[u, m, a, c]


@njit(cache=True, nogil=True, inline="always")
def _sample(L, first, fext, ref, umax, div_limit):
    """Force, sensors and law at one sample for every row of the block (vectorised).

    Returns whether a running row left the divergence limit (BAD marks it).
    """
    for r in range(BLOCK):
        x0, x2, x3 = L[_f(_X, r)], L[_f(_X + 2, r)], L[_f(_X + 3, r)]
        x1 = L[_f(_X + 1, r)]
        force = contact_force(x2, x3, L[_f(_XC, r)], L[_f(_XCD, r)], L[_f(_KC, r)],
                              L[_f(_CC, r)]) + fext
        L[_f(_FMAX, r)] = max(L[_f(_FMAX, r)], force)
        live = L[_f(_LIVE, r)]      # every load before any test: no branch in the loop
        ok = ((abs(x0) <= div_limit) & (abs(x1) <= div_limit) & (abs(x2) <= div_limit)
              & (abs(x3) <= div_limit))
        bad = (not ok) & (live != 0.0)
        L[_f(_BAD, r)] = 1.0 if bad else 0.0
        # ideal sensors, as the general loop's position_measure and force_filter with no
        # noise, no harmonics, no filter pole and no resolution
        qm = quantise(x0 + 0.0, 0.0)
        prev = L[_f(_FF, r)]
        ff = force_filter(force if first else prev, force, 0.0, 0.0)
        L[_f(_FF, r)] = ff
        fm = quantise(ff, 0.0)
        e = ref - qm
        xf, de = filtered_derivative(e, L[_f(_XF, r)], L[_f(_EP, r)], L[_f(_LAW + 7, r)],
                                     L[_f(_LAW + 8, r)], L[_f(_LAW + 9, r)])
        L[_f(_XF, r)] = xf
        L[_f(_EP, r)] = e
        u, integ = impedance_pi(e, de, fm, L[_f(_LAW, r)], L[_f(_LAW + 1, r)], L[_f(_LAW + 2, r)],
                                L[_f(_INT, r)], L[_f(_LAW + 3, r)], L[_f(_LAW + 4, r)],
                                L[_f(_LAW + 5, r)], L[_f(_LAW + 6, r)])
        L[_f(_INT, r)] = integ
        L[_f(_U, r)] = min(max(u, -umax), umax)
    return _any(L, _BAD)


@njit(cache=True, nogil=True, inline="always")
def _state_row(L, r, m1, a, x0, x1, x2, x3, w0, w1, w2):
    """Row ``a`` of Phi[mode] x + Gam[mode] w for block row r, in step_full's order of operations."""
    p = _PHI + a * _N
    g = _GAM + a * _R
    q = _N * _N
    s = _N * _R
    acc = 0.0
    acc += _pick(m1, L[_f(p, r)], L[_f(p + q, r)]) * x0
    acc += _pick(m1, L[_f(p + 1, r)], L[_f(p + 1 + q, r)]) * x1
    acc += _pick(m1, L[_f(p + 2, r)], L[_f(p + 2 + q, r)]) * x2
    acc += _pick(m1, L[_f(p + 3, r)], L[_f(p + 3 + q, r)]) * x3
    acc += _pick(m1, L[_f(g, r)], L[_f(g + s, r)]) * w0
    acc += _pick(m1, L[_f(g + 1, r)], L[_f(g + 1 + s, r)]) * w1
    acc += _pick(m1, L[_f(g + 2, r)], L[_f(g + 2 + s, r)]) * w2
    return acc


@njit(cache=True, nogil=True, inline="always")
def _step(L, fext):
    """One internal step of every row without events (vectorised).

    Returns whether a running row's contact guard changed sign in the step (HIT marks it,
    and its state stays at the step's start for the event code).
    """
    for r in range(BLOCK):
        xc, xcd, cok = L[_f(_XC, r)], L[_f(_XCD, r)], L[_f(_COK, r)]
        x0, x1 = L[_f(_X, r)], L[_f(_X + 1, r)]
        x2, x3 = L[_f(_X + 2, r)], L[_f(_X + 3, r)]
        m1 = contact_guard(x2, x3, xc, xcd, cok) > 0.0
        w0 = L[_f(_U, r)]
        w1 = L[_f(_W1, r)] if m1 else 0.0
        e0 = _state_row(L, r, m1, 0, x0, x1, x2, x3, w0, w1, fext)
        e1 = _state_row(L, r, m1, 1, x0, x1, x2, x3, w0, w1, fext)
        e2 = _state_row(L, r, m1, 2, x0, x1, x2, x3, w0, w1, fext)
        e3 = _state_row(L, r, m1, 3, x0, x1, x2, x3, w0, w1, fext)
        loc, live = L[_f(_LOC, r)], L[_f(_LIVE, r)]
        hit = (loc != 0.0) & ((contact_guard(e2, e3, xc, xcd, cok) > 0.0) != m1) & (live != 0.0)
        L[_f(_HIT, r)] = 1.0 if hit else 0.0
        L[_f(_X, r)] = x0 if hit else e0
        L[_f(_X + 1, r)] = x1 if hit else e1
        L[_f(_X + 2, r)] = x2 if hit else e2
        L[_f(_X + 3, r)] = x3 if hit else e3
    return _any(L, _HIT)


@njit(cache=True, nogil=True)
def _block(b0, cnt, Phi, Gam, Maug, which, x0, h, n_sub, n_samples, cpar, xc_a, xcd_a, fext_a,
           ref, umax, div_limit, law, law_s, status, n_events, t_end, fmax, force_end):
    L = np.empty(_FIELDS * BLOCK)
    _gather(L, b0, cnt, Phi, Gam, which, x0, cpar, xc_a, xcd_a, law, law_s)
    alive = np.zeros(BLOCK, np.bool_)
    n_ev = np.zeros(BLOCK, np.int64)
    for r in range(cnt):
        alive[r] = True
    fext = fext_a[0]
    # scratch of the scalar event code (no friction: its arrays are placeholders)
    x = np.empty(_N)
    w = np.zeros(_R)
    xe, xm, xb, xt = np.empty(_N), np.empty(_N), np.empty(_N), np.empty(_N)
    fpar, hold_row, fstate = np.zeros(3), np.zeros(_N), np.zeros(3)
    events = np.empty((0, 2))
    # no friction, and no friction event: values rather than constants, so that the event
    # code's compiled form is the general loop's (run_core, run_batch), compiled once for all
    friction, no_fev = fpar[0] != 0.0, events.shape[0]
    live = cnt
    for kk in range(n_samples + 1):
        if _sample(L, kk == 0, fext, ref, umax, div_limit):
            for r in range(cnt):
                if alive[r] and L[_f(_BAD, r)] != 0.0:
                    alive[r] = False
                    L[_f(_LIVE, r)] = 0.0
                    live -= 1
                    status[b0 + r] = DIVERGED
                    t_end[b0 + r] = kk * n_sub * h
                    fmax[b0 + r] = L[_f(_FMAX, r)]
        if kk == n_samples or live == 0:
            break
        for jj in range(n_sub):
            j = kk * n_sub + jj
            if not _step(L, fext):
                continue
            for r in range(cnt):
                if alive[r] and L[_f(_HIT, r)] != 0.0:
                    i = b0 + r
                    u_idx = which[i]
                    for a in range(_N):
                        x[a] = L[_f(_X + a, r)]
                    done, ne, _ = _resolve_step(
                        Phi[u_idx], Gam[u_idx], Maug[u_idx], Phi[u_idx], Gam[u_idx], Maug[u_idx],
                        x, L[_f(_U, r)], j, h, cpar[i, 0], cpar[i, 1], L[_f(_COK, r)],
                        L[_f(_LOC, r)] != 0.0, friction,
                        xc_a[i], xcd_a[i], fext_a, fpar, hold_row, fstate, events, n_ev[r],
                        events, no_fev, w, xe, xm, xb, xt)
                    n_ev[r] = ne
                    for a in range(_N):
                        L[_f(_X + a, r)] = x[a]
                    if not done:
                        alive[r] = False
                        L[_f(_LIVE, r)] = 0.0
                        live -= 1
                        status[i] = CHATTER
                        t_end[i] = j * h
                        fmax[i] = L[_f(_FMAX, r)]
    for r in range(cnt):
        i = b0 + r
        n_events[i] = n_ev[r]
        for a in range(_N):
            x0[i, a] = L[_f(_X + a, r)]
        if alive[r]:
            status[i] = OK
            t_end[i] = n_samples * n_sub * h
            fmax[i] = L[_f(_FMAX, r)]
        xf = x0[i]
        f_end = fext_a[fext_a.shape[0] - 1]
        xc_end = xc_a[i, xc_a.shape[1] - 1]
        if xf[2] - xc_end > 0.0:   # in contact: the contact force (without F_ext), as run_batch
            f_end = contact_force(xf[2], xf[3], xc_end, xcd_a[i, xcd_a.shape[1] - 1],
                                  cpar[i, 0], cpar[i, 1])
        force_end[i] = f_end


@njit(cache=True, parallel=True)
def run_blocks(Phi, Gam, Maug, which, x0, h, n_sub, n_samples, cpar, xc_a, xcd_a, fext_a, ref,
               umax, div_limit, law, law_s, status, n_events, t_end, fmax, force_end):
    """The sweep of :func:`._kernel.run_batch` in blocks of :data:`BLOCK` rows, blocks in parallel.

    Arguments as run_batch's, and: ``ref`` the constant reference, ``umax`` the loop's torque
    limit, ``law`` (10, N) and ``law_s`` (3, N) from
    :func:`forcekit.control.kernels.impedance_columns`; ``xc_a, xcd_a`` (N, 1) and
    ``fext_a`` (1,) constant.  x0 (N, 4) is overwritten with the final states.
    """
    N = x0.shape[0]
    n_blocks = (N + BLOCK - 1) // BLOCK
    for b in prange(n_blocks):
        b0 = b * BLOCK
        _block(b0, min(BLOCK, N - b0), Phi, Gam, Maug, which, x0, h, n_sub, n_samples, cpar,
               xc_a, xcd_a, fext_a, ref, umax, div_limit, law, law_s, status, n_events, t_end,
               fmax, force_end)
