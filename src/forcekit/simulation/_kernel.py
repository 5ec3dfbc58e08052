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
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from ..control.kernels import controller_step
from ..control._measurement import M_F, M_Q, M_R, M_SIZE, M_T, M_X
from .._core.expm import expm_scaled

OK, DIVERGED, CHATTER = 0, 1, 2
_MAX_SWITCHES_PER_STEP = 8
_ROOT_ITER = 100


@njit(cache=True, nogil=True, inline="always")
def _at(a, i):
    return a[i] if a.shape[0] > 1 else a[0]


@njit(cache=True, nogil=True)
def _guard(x, xc, xcd, c_over_k):
    pen = x[2] - xc
    return min(pen, pen + c_over_k * (x[3] - xcd))


@njit(cache=True, nogil=True)
def _guard_rate(Maug, x, w, xc, xcd, c_over_k):
    """Time derivative of the guard along the solution in the current mode."""
    pen = x[2] - xc
    if pen <= pen + c_over_k * (x[3] - xcd):
        return x[3]
    n = x.shape[0]
    acc = 0.0
    for j in range(n):
        acc += Maug[3, j] * x[j]
    for j in range(w.shape[0]):
        acc += Maug[3, n + j] * w[j]
    return x[3] + c_over_k * acc


@njit(cache=True, nogil=True)
def _propagate_frac(Maug, x, w, tau, out):
    """out = x(tau) from x under held inputs w, by the augmented exponential."""
    n = x.shape[0]
    T = expm_scaled(Maug, tau)
    for i in range(n):
        acc = 0.0
        for j in range(n):
            acc += T[i, j] * x[j]
        for j in range(w.shape[0]):
            acc += T[i, n + j] * w[j]
        out[i] = acc


@njit(cache=True, nogil=True)
def _step_full(Phi, Gam, x, w, out):
    n = x.shape[0]
    for i in range(n):
        acc = 0.0
        for j in range(n):
            acc += Phi[i, j] * x[j]
        for j in range(w.shape[0]):
            acc += Gam[i, j] * w[j]
        out[i] = acc


@njit(cache=True, nogil=True)
def _hold(hold_row, x, u):
    """The torque friction must supply to keep the motor still (Nm)."""
    acc = 0.0
    for j in range(x.shape[0]):
        acc += hold_row[j] * x[j]
    return -acc - u


@njit(cache=True, nogil=True)
def _fric_guard(fpar, hold_row, fstate, x, u):
    """Positive while the motor mode holds: s w1 slipping, Fs - |hold| stuck."""
    if fstate[1] != 0.0:
        return fpar[2] - abs(_hold(hold_row, x, u))
    return fstate[2] * x[1]


@njit(cache=True, nogil=True)
def _settle(fpar, hold_row, fstate, x, u):
    """Motor mode at w1 = 0: stuck if friction can hold it, else slipping the net way."""
    req = _hold(hold_row, x, u)
    if abs(req) <= fpar[2]:
        fstate[1] = 1.0
    else:
        fstate[1] = 0.0
        fstate[2] = -1.0 if req > 0.0 else 1.0


@njit(cache=True, nogil=True)
def _switch_motor(fpar, hold_row, fstate, x, u):
    """The motor's next mode where its guard reaches zero at x (w1 set to 0 if it stops)."""
    if fstate[1] != 0.0:
        fstate[1] = 0.0
        fstate[2] = -1.0 if _hold(hold_row, x, u) > 0.0 else 1.0
    else:
        x[1] = 0.0
        _settle(fpar, hold_row, fstate, x, u)


@njit(cache=True, nogil=True)
def _advance_friction(Phi, Gam, Maug, Phi_s, Gam_s, Maug_s, x, u, j0, h, n_sub, k_c, c_c,
                      c_over_k, locate, xc_a, xcd_a, fext_a, fpar, hold_row, fstate, events, n_ev,
                      w, xe, xm, xb):
    """One sample of the plant with contact and stick-slip friction (state x updated in place).

    The semantics of :class:`~forcekit.simulation._stepper.PlantStepper`:
    slipping, Coulomb friction offsets the held torque (``u - Fc s``); stuck,
    the motor's rows are held (the ``_s`` matrices).  A switch inside a step is
    bracketed by bisection on the exact solution (the earliest of the contact
    and motor guards), and the propagation restarts just past it.
    ``w``, ``xe``, ``xm``, ``xb`` are the caller's scratch arrays.  Returns
    (status, n_events, t).
    """
    if fstate[0] == 0.0:
        fstate[0] = 1.0
        if x[1] == 0.0:
            _settle(fpar, hold_row, fstate, x, u)
        else:
            fstate[1] = 0.0
            fstate[2] = 1.0 if x[1] > 0.0 else -1.0
    for jj in range(n_sub):
        j = j0 + jj
        xc, xcd = _at(xc_a, j), _at(xcd_a, j)
        w[2] = _at(fext_a, j)
        tau_left = h
        done = False
        for _sw in range(64):
            if _fric_guard(fpar, hold_row, fstate, x, u) < 0.0:
                # the held torque breaks the motor away (or it no longer holds) at once
                _switch_motor(fpar, hold_row, fstate, x, u)
            mode = 1 if _guard(x, xc, xcd, c_over_k) > 0.0 else 0
            stuck = fstate[1] != 0.0
            w[0] = u if stuck else u - fpar[1] * fstate[2]
            w[1] = -(k_c * xc + c_c * xcd) if mode == 1 else 0.0
            M = Maug_s[mode] if stuck else Maug[mode]
            if tau_left == h:
                if stuck:
                    _step_full(Phi_s[mode], Gam_s[mode], x, w, xe)
                else:
                    _step_full(Phi[mode], Gam[mode], x, w, xe)
            else:
                _propagate_frac(M, x, w, tau_left, xe)
            c_ch = locate and (1 if _guard(xe, xc, xcd, c_over_k) > 0.0 else 0) != mode
            m_ch = _fric_guard(fpar, hold_row, fstate, xe, u) < 0.0
            if not c_ch and not m_ch:
                x[:] = xe
                done = True
                break
            # bracket the earliest switch: nothing changed at a, something at b
            a, b = 0.0, tau_left
            xb[:] = xe
            for _ in range(_ROOT_ITER):
                tm = 0.5 * (a + b)
                _propagate_frac(M, x, w, tm, xm)
                changed = (locate and (1 if _guard(xm, xc, xcd, c_over_k) > 0.0 else 0) != mode) \
                    or _fric_guard(fpar, hold_row, fstate, xm, u) < 0.0
                if changed:
                    b = tm
                    xb[:] = xm
                else:
                    a = tm
                if b - a <= 4e-12 * h:
                    break
            t_ev = j * h + (h - tau_left) + b
            if _fric_guard(fpar, hold_row, fstate, xb, u) < 0.0:
                _switch_motor(fpar, hold_row, fstate, xb, u)
            if locate and (1 if _guard(xb, xc, xcd, c_over_k) > 0.0 else 0) != mode:
                if n_ev < events.shape[0]:
                    events[n_ev, 0] = t_ev
                    events[n_ev, 1] = 1.0 - mode
                n_ev += 1
            x[:] = xb
            tau_left -= b
            if tau_left <= 1e-14 * h:
                done = True
                break
        if not done:
            return CHATTER, n_ev, j * h
    return OK, n_ev, (j0 + n_sub) * h


@njit(cache=True, nogil=True)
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
    ``Phi_s, Gam_s, Maug_s`` (see :func:`_advance_friction`).
    """
    n = x0.shape[0]
    friction = fpar[0] != 0.0
    fstate = np.zeros(3)          # decided, stuck, sign
    xm, xb = np.empty(n), np.empty(n)     # scratch of the friction branch
    k_c, c_c, g_c = cpar[0], cpar[1], cpar[2]
    c_over_k = c_c / k_c
    locate = g_c != 0.0
    record = rec_x.shape[0] > 0
    x = x0.copy()
    xe = np.empty(n)
    w = np.zeros(3)
    m = np.empty(M_SIZE)
    n_ev = 0
    fmax = 0.0
    f_filt = 0.0
    u = 0.0
    for kk in range(n_samples + 1):
        j0 = kk * n_sub
        t = kk * n_sub * h
        xc, xcd = _at(xc_a, j0), _at(xcd_a, j0)
        # --- true contact force and divergence check at the sample
        pen = x[2] - xc
        force = _at(fext_a, j0)  # the end effector feels the external force too
        if pen > 0.0:
            force += max(k_c * pen + c_c * (x[3] - xcd), 0.0)
        fmax = max(fmax, force)
        bad = False
        for i in range(n):
            if not (abs(x[i]) <= div_limit):
                bad = True
        if bad:
            return DIVERGED, n_ev, t, fmax
        # --- sensors
        q = x[0]
        qm = q + _at(q_noise, kk)
        for hh in range(harm.shape[0]):
            qm += harm[hh, 1] * math.sin(harm[hh, 0] * q + harm[hh, 2])
        if q_res > 0.0:
            qm = q_res * math.floor(qm / q_res + 0.5)
        fn = force + _at(f_noise, kk)
        if kk == 0:
            f_filt = force
        f_filt = f_pole * f_filt + (1.0 - f_pole) * fn
        fm = f_filt
        if f_res > 0.0:
            fm = f_res * math.floor(fm / f_res + 0.5)
        if record:
            for i in range(n):
                rec_x[kk, i] = x[i]
            rec_f[kk] = force
            rec_qm[kk] = qm
            rec_fm[kk] = fm
        if kk == n_samples:
            break
        # --- controller
        m[M_T] = t
        m[M_Q] = qm
        m[M_F] = fm
        m[M_R] = _at(ref_a, kk)
        for i in range(4):
            m[M_X + i] = x[i] if allow_true else math.nan
        u = controller_step(kind, cp, cs, m) if kind >= 0 else user_step(cp, cs, m)
        u = min(max(u, -umax), umax)
        if record:
            rec_u[kk] = u
        w[0] = u
        if friction:
            st, n_ev, t_ev = _advance_friction(Phi, Gam, Maug, Phi_s, Gam_s, Maug_s, x, u, j0, h,
                                               n_sub, k_c, c_c, c_over_k, locate, xc_a, xcd_a,
                                               fext_a, fpar, hold_row, fstate, events, n_ev,
                                               w, xe, xm, xb)
            if st != OK:
                return st, n_ev, t_ev, fmax
            continue
        # --- plant over the sample, internal step by internal step
        for jj in range(n_sub):
            j = j0 + jj
            xc, xcd = _at(xc_a, j), _at(xcd_a, j)
            w[2] = _at(fext_a, j)
            tau_left = h
            switches = 0
            while True:
                mode = 1 if _guard(x, xc, xcd, c_over_k) > 0.0 else 0
                w[1] = -(k_c * xc + c_c * xcd) if mode == 1 else 0.0
                if tau_left == h:
                    _step_full(Phi[mode], Gam[mode], x, w, xe)
                else:
                    _propagate_frac(Maug[mode], x, w, tau_left, xe)
                new_mode = 1 if _guard(xe, xc, xcd, c_over_k) > 0.0 else 0
                if not locate or new_mode == mode:
                    break
                # locate the switch in (0, tau_left): Newton on the exact
                # solution, safeguarded by the bracket [a, b] (old mode at a,
                # new mode at b), bisection when a step leaves it
                a, b = 0.0, tau_left
                xb = xe.copy()
                xm = np.empty(n)
                g0 = _guard(x, xc, xcd, c_over_k)
                d0 = _guard_rate(Maug[mode], x, w, xc, xcd, c_over_k)
                tm = -g0 / d0 if d0 != 0.0 else 0.5 * b
                if not (a < tm < b):
                    tm = 0.5 * (a + b)
                for _ in range(_ROOT_ITER):
                    _propagate_frac(Maug[mode], x, w, tm, xm)
                    gm = _guard(xm, xc, xcd, c_over_k)
                    old_side = (gm > 0.0) == (mode == 1)
                    if old_side:
                        a = tm
                    else:
                        b = tm
                        xb[:] = xm
                    if b - a <= 4e-12 * h:
                        break
                    dm = _guard_rate(Maug[mode], xm, w, xc, xcd, c_over_k)
                    tn = tm - gm / dm if dm != 0.0 else -1.0
                    if abs(tn - tm) <= 1e-12 * h:
                        # converged: step just across the root to close the bracket
                        tn = tn + 1e-12 * h if old_side else tn - 1e-12 * h
                    if not (a < tn < b):
                        tn = 0.5 * (a + b)
                    tm = tn
                # continue just past the switch, in the new mode
                x[:] = xb
                t_ev = j * h + (h - tau_left) + b
                if n_ev < events.shape[0]:
                    events[n_ev, 0] = t_ev
                    events[n_ev, 1] = 1.0 - mode
                n_ev += 1
                tau_left -= b
                switches += 1
                if switches > _MAX_SWITCHES_PER_STEP:
                    return CHATTER, n_ev, t_ev, fmax
                if tau_left <= 1e-14 * h:
                    xe[:] = x
                    break
            x[:] = xe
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
        pen = xf[2] - _at(xc_a[i], xc_a.shape[1] - 1)
        f_end = _at(fext_a, fext_a.shape[0] - 1)
        if pen > 0.0:
            f_end = max(cpar[i, 0] * pen + cpar[i, 1] * (xf[3] - _at(xcd_a[i], xcd_a.shape[1] - 1)), 0.0)
        force_end[i] = f_end
