"""The compiled sampled-data loop: exact propagation, contact events, sensors, controller.

Layout of one run (all arrays float64):

* ``Phi[m]``, ``Gam[m]``: the internal step's transition matrices for contact mode
  ``m`` (0 free, 1 in contact), inputs ``w = [u, -(k xc + c xc'), F_ext]``;
  the force at the end effector (recorded, and seen by the force sensor) is the
  contact force plus ``F_ext``;
* ``Maug[m] = [[A_m, E], [0, 0]]``: the augmented generator, exponentiated at a
  fraction of the step where a contact switch is located;
* signals sampled on the internal grid (``xc``, ``xcd``, ``fext``) or on the
  controller grid (``ref``, sensor noise); a length-1 array means "constant".

The guard of the contact is ``min(x3 - xc, x3 - xc + (c/k)(x4 - xc'))``: positive
exactly when the one-sided spring-damper of eq. (5.1) pushes.

Nothing of the hybrid semantics is written here: the plant's sample
(:func:`._hybrid.advance_sample`'s calls: :func:`._hybrid.whole_step` each
internal step, :func:`._hybrid.resolve_step` where it finds an event, with the
guards, modes, the root finder, the chatter limit), the contact force and the sensors (:mod:`forcekit.models.hybrid`) and
the measurement builder (:mod:`forcekit.control`) are the plain functions the
Python engine runs, compiled from the same source.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from .._core.jit import alias_free_pipeline, twin
from ..control import SignalLayout
from ..control.kernels import controller_step, put_joint, put_time, put_true_state
from ..models.kernels import contact_force, force_filter, position_measure, quantise
from . import _hybrid
from ._hybrid import CHATTER, CHATTER_LIMIT, DIVERGED, OK

__all__ = ["run_core", "run_batch", "OK", "DIVERGED", "CHATTER", "CHATTER_LIMIT"]

_M_SIZE = SignalLayout(n_joints=1).size
_at = twin(_hybrid.at)
# the sample's plant, inlined (run_core's pipeline drops the copies of its array arguments)
_advance_sample = twin(_hybrid.advance_sample)


@njit(cache=True, nogil=True, pipeline_class=alias_free_pipeline())
def run_core(Phi, Gam, Maug, x0, h, n_sub, n_samples, cpar, xc_a, xcd_a, fext_a,
             kind, cp, cs, harm, q_res, q_noise, f_pole, f_res, f_noise, ref_a,
             allow_true, umax, div_limit, rec_x, rec_u, rec_f, rec_qm, rec_fm, events,
             fpar, hold_row, Phi_s, Gam_s, Maug_s, user_step):
    """Simulate one run; returns (status, n_events, t_fail, max_force).

    ``kind, user_step`` come from :func:`forcekit.control.kernels.kernel_arguments`:
    a built-in law's dispatch code (``kind >= 0``), or a user's compiled kernel
    called through its pointer (``kind < 0``).

    ``fpar = [on, Fc, Fs]`` switches on the motor's stick-slip friction, with
    ``hold_row`` (row 1 of A over B[1]) and the stuck-motor matrices
    ``Phi_s, Gam_s, Maug_s`` (see :func:`._hybrid.advance_sample`).
    """
    n = x0.shape[0]
    fstate = np.zeros(3)          # decided, stuck, sign
    fevents = np.empty((0, 2))    # stick-slip switches are counted, not kept
    n_fev = 0
    xm, xb, xt = np.empty(n), np.empty(n), np.empty(n)
    k_c, c_c, g_c = cpar[0], cpar[1], cpar[2]
    c_over_k = c_c / k_c
    locate = g_c != 0.0
    record = rec_x.shape[0] > 0
    x = x0.copy()
    xe = np.empty(n)
    w = np.zeros(3)
    m = np.empty(_M_SIZE)
    n_ev = 0
    fmax = 0.0
    f_filt = 0.0
    u = 0.0
    for kk in range(n_samples + 1):
        j0 = kk * n_sub
        t = kk * n_sub * h
        # --- true force at the end effector (contact plus external) and divergence check
        force = contact_force(x[2], x[3], _at(xc_a, j0), _at(xcd_a, j0), k_c, c_c) + _at(fext_a, j0)
        fmax = max(fmax, force)
        bad = False
        for i in range(n):
            if not (abs(x[i]) <= div_limit):
                bad = True
        if bad:
            return DIVERGED, n_ev, t, fmax
        # --- sensors
        qm = position_measure(x[0], _at(q_noise, kk), harm, q_res)
        f_filt = force_filter(force if kk == 0 else f_filt, force, _at(f_noise, kk), f_pole)
        fm = quantise(f_filt, f_res)
        if record:
            for i in range(n):
                rec_x[kk, i] = x[i]
            rec_f[kk] = force
            rec_qm[kk] = qm
            rec_fm[kk] = fm
        if kk == n_samples:
            break
        # --- controller
        put_time(m, t)
        put_joint(m, 1, 0, qm, fm, _at(ref_a, kk))
        put_true_state(m, 1, 0, x, allow_true)
        u = controller_step(kind, cp, cs, m) if kind >= 0 else user_step(cp, cs, m)
        u = min(max(u, -umax), umax)
        if record:
            rec_u[kk] = u
        # --- plant over the sample
        st, n_ev, n_fev, t_end = _advance_sample(
            Phi, Gam, Maug, Phi_s, Gam_s, Maug_s, x, u, j0, h, n_sub, k_c, c_c, c_over_k, locate,
            xc_a, xcd_a, fext_a, fpar, hold_row, fstate, events, n_ev, fevents, n_fev,
            w, xe, xm, xb, xt)
        if st != OK:
            return st, n_ev, t_end, fmax
    x0[:] = x  # hand the final state back
    return OK, n_ev, n_samples * n_sub * h, fmax


@njit(cache=True, parallel=True)
def run_batch(Phi, Gam, Maug, which, x0, h, n_sub, n_samples, cpar, xc_a, xcd_a, fext_a,
              kind, cp, cs, harm, q_res, q_noise, f_pole, f_res, f_noise, ref_a,
              allow_true, umax, div_limit, rec_x, rec_u, rec_f, rec_qm, rec_fm,
              status, n_events, t_end, fmax, force_end, fpar, hold_row, Phi_s, Gam_s, Maug_s, user_step):
    """Many runs at once, one row each (parallel over rows).

    The step matrices are stored once per distinct contact: Phi (U,2,n,n),
    Gam (U,2,n,3), Maug (U,2,n+3,n+3), and row i uses entry ``which[i]``.
    Friction (``fpar``, ``hold_row``) is the same for every row; its stuck-motor
    matrices ``Phi_s, Gam_s, Maug_s`` are stored like Phi per distinct contact.
    Per-row arrays carry a leading row axis: x0 (N,n) (overwritten with the
    final states), cpar (N,3),
    xc_a / xcd_a (N, L), cp (N, P), cs (N, S).  Recording arrays are (N, ...) or
    empty (0, ...) for summaries only.
    """
    N = x0.shape[0]
    record = rec_x.shape[0] > 0
    for i in prange(N):
        ev = np.empty((0, 2))
        if record:
            st, ne, te, fm = run_core(
                Phi[which[i]], Gam[which[i]], Maug[which[i]], x0[i], h, n_sub, n_samples, cpar[i], xc_a[i], xcd_a[i],
                fext_a, kind, cp[i], cs[i], harm, q_res, q_noise, f_pole, f_res, f_noise, ref_a,
                allow_true, umax, div_limit, rec_x[i], rec_u[i], rec_f[i], rec_qm[i], rec_fm[i], ev,
                fpar, hold_row, Phi_s[which[i]], Gam_s[which[i]], Maug_s[which[i]], user_step)
        else:
            n = x0.shape[1]
            st, ne, te, fm = run_core(
                Phi[which[i]], Gam[which[i]], Maug[which[i]], x0[i], h, n_sub, n_samples, cpar[i], xc_a[i], xcd_a[i],
                fext_a, kind, cp[i], cs[i], harm, q_res, q_noise, f_pole, f_res, f_noise, ref_a,
                allow_true, umax, div_limit, np.empty((0, n)), np.empty(0), np.empty(0),
                np.empty(0), np.empty(0), ev, fpar, hold_row, Phi_s[which[i]], Gam_s[which[i]],
                Maug_s[which[i]], user_step)
        status[i] = st
        n_events[i] = ne
        t_end[i] = te
        fmax[i] = fm
        xf = x0[i]
        xc_end = _at(xc_a[i], xc_a.shape[1] - 1)
        f_end = _at(fext_a, fext_a.shape[0] - 1)
        if xf[2] - xc_end > 0.0:   # in contact: the contact force (without F_ext, as before)
            f_end = contact_force(xf[2], xf[3], xc_end, _at(xcd_a[i], xcd_a.shape[1] - 1),
                                  cpar[i, 0], cpar[i, 1])
        force_end[i] = f_end
