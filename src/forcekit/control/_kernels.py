"""Compiled step functions of the built-in discrete controllers.

Each kernel has the signature ``step(p, s, m) -> u``: ``p`` the packed
parameters (read only), ``s`` the controller state (updated in place), ``m`` the
measurement vector laid out as in :mod:`forcekit.control._measurement`, and ``u``
the torque command (Nm).  The same function is called by a controller's
``step()`` (and so by a real-time loop) and inlined in the compiled simulator:
one implementation, two callers.

Discretisation (all exact at the period Ts, input held between samples):

* filtered derivative s/(Tf s + 1), state-space ``xf' = (e - xf)/Tf``,
  ``de = (e - xf)/Tf``: the ramp-invariant (first-order-hold) equivalent,
  ``xf_k = a xf_{k-1} + (1 - a) e_{k-1} + b (e_k - e_{k-1})`` with
  ``a = exp(-Ts/Tf)``, ``b = 1 - (Tf/Ts)(1 - a)``, exact when e varies linearly
  between samples.  The input is a sampled position, not a held signal: the
  zero-order-hold equivalent would read a ramp's slope as Ts/((1 - a) Tf) times
  too large (1.27 at Ts = 5 ms, Tf = 10 ms);
* first-order reference prefilter 1/(Tp s + 1): ``r_f <- a r_f + (1 - a) r``;
* integrators: forward Euler, with back-calculation anti-windup
  ``I <- I + Ts (Kc/Ti) yi + (Ts/Tt)(u - v)`` (Astrom & Hagglund 2006, sec. 3.5).
"""

from __future__ import annotations

import math

import numpy as np
from numba import cfunc, float64, njit

from .._core import jit  # noqa: F401  (drops stale compiled kernels before compiling)
from ._layout import *  # noqa: F403  (the slot numbers; numba reads them as constants)
from ._measurement import M_F, M_Q, M_R, M_T, M_X
from . import _signals
from .._core.errors import ParameterError

# --- the measurement builder, compiled from the one source (_signals) ---------
put_time = njit(cache=True, nogil=True, inline="always")(_signals.put_time)
put_joint = njit(cache=True, nogil=True, inline="always")(_signals.put_joint)
put_true_state = njit(cache=True, nogil=True, inline="always")(_signals.put_true_state)
put_wrench = njit(cache=True, nogil=True, inline="always")(_signals.put_wrench)

# --- impedance control, eqs. (5.2)-(5.4) -------------------------------------


@njit(cache=True, nogil=True, inline="always")
def filtered_derivative(e, xf_prev, e_prev, a, b, inv_tf):
    """Filtered derivative s/(Tf s + 1) of the sampled signal e, on scalars: ``(xf, de)``.

    ``xf_prev, e_prev`` are the filter's state and the previous sample; the next state is
    ``(xf, e)``.  Written on scalars so that a compiled loop over many rows vectorises it.
    """
    xf = a * xf_prev + (1.0 - a) * e_prev + b * (e - e_prev)
    return xf, (e - xf) * inv_tf


@njit(cache=True, nogil=True, inline="always")
def _derivative(e, s, i_xf, a, b, inv_tf):
    """Filtered derivative s/(Tf s + 1) of the sampled signal e (state s[i_xf], s[i_xf + 1])."""
    xf, de = filtered_derivative(e, s[i_xf], s[i_xf + 1], a, b, inv_tf)
    s[i_xf] = xf
    s[i_xf + 1] = e
    return de


@njit(cache=True, nogil=True, inline="always")
def impedance_pi(e, de, F, K, D, Kc, integral, umax, Ts, inv_Ti, aw):
    """The PI impedance law (5.4) on scalars: ``(u, the integrator's next value)``.

    ``yi = K e + D de - F``, ``v = Kc yi + I``, ``u`` = v limited to ``umax``, and
    ``I + Ts (Kc/Ti) yi + aw (u - v)`` (back-calculation).  :func:`impedance_step` and the
    batch engine's loop over rows (which vectorises it) both run this one source.
    """
    yi = K * e + D * de - F
    v = Kc * yi + integral
    u = min(max(v, -umax), umax)
    return u, integral + (Ts * Kc * inv_Ti * yi + aw * (u - v))


@njit(cache=True, nogil=True)
def impedance_step(p, s, m):
    q = m[M_Q]
    r = m[M_R]
    if p[IMP_HAS_PF] > 0.0:
        rf = s[IMP_S_RF]
        rf_dot = (r - rf) * p[IMP_INV_TP]
    else:
        rf = r
        rf_dot = 0.0
    e = rf - q  # dx1 = xr - x1 of (5.2)
    if p[IMP_VEL_TRUE] > 0.0:
        de = rf_dot - m[M_X + 1]
    else:
        de = _derivative(e, s, IMP_S_XF, p[IMP_AD], p[IMP_BD], p[IMP_INV_TF])
    u, s[IMP_S_INT] = impedance_pi(e, de, m[M_F], p[IMP_K], p[IMP_D], p[IMP_KC], s[IMP_S_INT],
                                   p[IMP_UMAX], p[IMP_TS], p[IMP_INV_TI], p[IMP_AW])
    if p[IMP_HAS_PF] > 0.0:
        s[IMP_S_RF] = p[IMP_AP] * rf + (1.0 - p[IMP_AP]) * r
    return u


#: The dispatch code of :func:`impedance_step` (its slot in ``_layout.BUILTIN_KERNELS``).
IMPEDANCE_KIND = BUILTIN_KERNELS.index("impedance_step")  # noqa: F405
#: The impedance parameters :func:`impedance_columns` gathers, in the order of its rows.
IMPEDANCE_COLUMNS = ("K", "D", "Kc", "umax", "Ts", "inv_Ti", "aw", "ad", "bd", "inv_Tf")


def impedance_columns(p, s):
    """Packed impedance parameters and states of many rows as columns for a loop over rows.

    ``p`` (N, IMP_NP) and ``s`` (N, IMP_NS) are rows of :meth:`ImpedanceController.parameters`
    and ``initial_state``.  Returns ``(params, state)``: ``params`` (10, N) in the order of
    :data:`IMPEDANCE_COLUMNS`, ``state`` (3, N) = integrator, derivative filter, previous
    error; or None when a row uses the reference prefilter or the true velocity (laws
    :func:`impedance_pi` and :func:`filtered_derivative` alone do not cover).
    """
    if p.shape[0] and (p[:, IMP_HAS_PF].max() > 0.0 or p[:, IMP_VEL_TRUE].max() > 0.0):
        return None
    slots = [IMP_K, IMP_D, IMP_KC, IMP_UMAX, IMP_TS, IMP_INV_TI, IMP_AW, IMP_AD, IMP_BD, IMP_INV_TF]
    params = np.ascontiguousarray(p[:, slots].T)
    state = np.ascontiguousarray(s[:, [IMP_S_INT, IMP_S_XF, IMP_S_EP]].T)
    return params, state


# --- PD position control (compliance control; inner loop of direct force) ----


@njit(cache=True, nogil=True, inline="always")
def _velocity(vel_true, a_d, b_d, inv_tf, m, s, i_xf):
    """Motor velocity: the true state, or the filtered derivative of q (state s[i_xf:i_xf+2])."""
    if vel_true > 0.0:
        return m[M_X + 1]
    return _derivative(m[M_Q], s, i_xf, a_d, b_d, inv_tf)


@njit(cache=True, nogil=True)
def pd_step(p, s, m):
    r = m[M_R]
    if p[PD_HAS_PF] > 0.0:
        rf = s[PD_S_RF]
        s[PD_S_RF] = p[PD_AP] * rf + (1.0 - p[PD_AP]) * r
    else:
        rf = r
    w = _velocity(p[PD_VEL_TRUE], p[PD_AD], p[PD_BD], p[PD_INV_TF], m, s, PD_S_XF)
    v = p[PD_KP] * (rf - m[M_Q]) - p[PD_KD] * w
    umax = p[PD_UMAX]
    return min(max(v, -umax), umax)


@njit(cache=True, nogil=True, inline="always")
def _outer_integral_step(dint, u, v, aw, limited, unlimited):
    """Increment of an outer force integrator: conditional integration while the
    torque saturates (u != v) in the direction that would deepen it, plus
    back-calculation from the limited position reference."""
    if (u < v and dint > 0.0) or (u > v and dint < 0.0):
        dint = 0.0
    return dint + aw * (limited - unlimited)


# --- direct force control: PI force loop around PD position loop (Fig 2.1) ---


@njit(cache=True, nogil=True)
def direct_force_step(p, s, m):
    r = m[M_R]  # force reference (N)
    if p[DF_HAS_PF] > 0.0:
        rf = s[DF_S_RF]
        s[DF_S_RF] = p[DF_AP] * rf + (1.0 - p[DF_AP]) * r
    else:
        rf = r
    ef = rf - m[M_F]
    # outer PI: position reference, limited, with back-calculation
    qv = s[DF_S_Q0] + p[DF_KF] * ef + s[DF_S_INT]
    qref = min(max(qv, p[DF_QMIN]), p[DF_QMAX])
    # inner PD
    w = _velocity(p[DF_VEL_TRUE], p[DF_AD], p[DF_BD], p[DF_INV_TF], m, s, DF_S_XF)
    v = p[DF_KP] * (qref - m[M_Q]) - p[DF_KD] * w
    umax = p[DF_UMAX]
    u = min(max(v, -umax), umax)
    s[DF_S_INT] += _outer_integral_step(p[DF_TS] * p[DF_KF] * p[DF_INV_TI] * ef, u, v,
                                        p[DF_AW], qref, qv)
    s[DF_S_QREF] = qref
    return u


# --- observer-based state feedback, eqs. (6.3), (6.8)-(6.10) ------------------


@njit(cache=True, nogil=True)
def observer_step(p, s, m):
    law = p[OB_LAW]
    r = m[M_R]
    F = m[M_F]
    umax = p[OB_UMAX]
    # observer (6.3) on the exactly sampled plant, current-estimator form:
    # predict from the last estimate and command, correct with this sample's y
    if s[OB_S_STARTED] > 0.0:
        x0, x1, x2, x3 = s[0], s[1], s[2], s[3]
        for i in range(4):
            row = OB_PHI + 4 * i
            s[OB_S_XH + i] = (p[row] * x0 + p[row + 1] * x1 + p[row + 2] * x2 + p[row + 3] * x3
                              + p[OB_GU + i] * s[OB_S_UP] + p[OB_GF + i] * s[OB_S_FP])
    s[OB_S_STARTED] = 1.0
    innovation = m[M_Q] - s[OB_S_XH]
    for i in range(4):
        s[OB_S_XH + i] += p[OB_KC + i] * innovation
    lx = 0.0
    for i in range(4):
        lx += p[OB_L + i] * s[OB_S_XH + i]
    if law == OB_LAW_FORCE:
        # outer PI: position reference from the force error (6.10), limited,
        # back-calculation on the limit, conditional integration on saturation
        ef = r - F
        rv = s[OB_S_R0] + p[OB_KF] * ef + s[OB_S_INT]
        rpos = min(max(rv, p[OB_RMIN]), p[OB_RMAX])
        v = -lx + p[OB_LR] * rpos
        u = min(max(v, -umax), umax)
        s[OB_S_INT] += _outer_integral_step(p[OB_TS] * p[OB_KF] * p[OB_INV_TI] * ef, u, v,
                                            p[OB_AW], rpos, rv)
        s[OB_S_RPOS] = rpos
    else:
        # u = -L (xhat - x_ref), x_ref = [r, 0, r, 0]   (6.9)
        v = -lx + (p[OB_L] + p[OB_L + 2]) * r
        if law == OB_LAW_IMPEDANCE and m[M_T] >= p[OB_TSW]:
            if s[OB_S_ON] == 0.0:
                # switching on the force term: start it from zero (bumpless)
                s[OB_S_ON] = 1.0
                s[OB_S_BUMP] = p[OB_C] * F
            v += -p[OB_C] * F + s[OB_S_BUMP]  # (6.8)
            s[OB_S_BUMP] *= p[OB_ABUMP]
        u = min(max(v, -umax), umax)
    s[OB_S_UP] = u
    s[OB_S_FP] = F
    return u


# --- observer with a load-torque state: impedance control with integral action --


@njit(cache=True, nogil=True)
def observer_load_step(p, s, m):
    F = m[M_F]
    # observer on the exactly sampled plant augmented with a constant load torque
    # on the arm, current-estimator form as observer_step
    if s[OL_S_STARTED] > 0.0:
        x0, x1, x2, x3, x4 = s[0], s[1], s[2], s[3], s[4]
        for i in range(5):
            row = OL_PHI + 5 * i
            s[OL_S_XH + i] = (p[row] * x0 + p[row + 1] * x1 + p[row + 2] * x2 + p[row + 3] * x3
                              + p[row + 4] * x4 + p[OL_GU + i] * s[OL_S_UP] + p[OL_GF + i] * s[OL_S_FP])
    s[OL_S_STARTED] = 1.0
    innovation = m[M_Q] - s[OL_S_XH]
    for i in range(5):
        s[OL_S_XH + i] += p[OL_KC + i] * innovation
    lx = 0.0
    for i in range(4):
        lx += p[OL_L + i] * s[OL_S_XH + i]
    # (6.8) plus the torque that holds the estimated load without deflecting the impedance
    v = -lx + (p[OL_L] + p[OL_L + 2]) * m[M_R] - p[OL_C] * F + p[OL_NLOAD] * s[OL_S_LOAD]
    umax = p[OL_UMAX]
    u = min(max(v, -umax), umax)
    # the observer is fed the applied (limited) torque: the load estimate does not wind up
    s[OL_S_UP] = u
    s[OL_S_FP] = F
    return u


@njit(cache=True, nogil=True)
def controller_step(kind, p, s, m):
    """Step built-in kernel number ``kind`` (its slot in ``_layout.BUILTIN_KERNELS``)."""
    if kind == 0:
        return impedance_step(p, s, m)
    elif kind == 1:
        return pd_step(p, s, m)
    elif kind == 2:
        return direct_force_step(p, s, m)
    elif kind == 3:
        return observer_step(p, s, m)
    else:
        return observer_load_step(p, s, m)


# the dispatch above and the registry's table must list the kernels in one order
_DISPATCHED = (impedance_step, pd_step, direct_force_step, observer_step, observer_load_step)
if tuple(f.__name__ for f in _DISPATCHED) != BUILTIN_KERNELS:  # noqa: F405
    raise ImportError("controller_step dispatches the kernels in another order than "
                      f"_layout.BUILTIN_KERNELS = {BUILTIN_KERNELS}")  # noqa: F405


# --- user kernels: compiled once each, passed to the compiled loop as a pointer --

#: The signature of a kernel passed to the compiled loop: ``u = step(p, s, m)``.
KERNEL_SIGNATURE = float64(float64[::1], float64[::1], float64[::1])


@cfunc(KERNEL_SIGNATURE, cache=True, nogil=True)
def no_user_kernel(p, s, m):
    """The loop's user-kernel argument for a built-in law (never called: kind >= 0)."""
    return math.nan


_USER_KERNELS: dict[object, object] = {}


def user_kernel(step):
    """The compiled (``cfunc``) twin of a user's ``step(p, s, m) -> u``, built once per function.

    Numba caches it on disk beside the function's module when that module is a
    file (a ``cfunc`` of a function defined at a module's top level).
    """
    compiled = _USER_KERNELS.get(step)
    if compiled is None:
        try:
            try:
                compiled = cfunc(KERNEL_SIGNATURE, cache=True, nogil=True)(step)
            except RuntimeError as exc:
                if "cannot cache" not in str(exc):
                    raise
                # defined where Numba cannot keep a cache file (an interactive session)
                compiled = cfunc(KERNEL_SIGNATURE, nogil=True)(step)
        except Exception as exc:  # numba's typing errors are many classes
            raise ParameterError(
                f"kernel {getattr(step, '__qualname__', step)!r}: Numba could not compile it as "
                f"step(p, s, m) -> float ({type(exc).__name__}: {str(exc).splitlines()[0]}); "
                "use engine='python' or write it in the Numba subset") from None
        _USER_KERNELS[step] = compiled
    return compiled


def kernel_arguments(law):
    """``(kind, user_kernel)`` the compiled loop takes for a registered law.

    ``kind`` is the built-in kernel's dispatch code or ``USER_KIND``; the user
    kernel is the law's compiled ``step`` (:func:`no_user_kernel` for a built-in).
    """
    from ._registry import kernel_entry

    entry = kernel_entry(law)
    if entry is None:
        raise ParameterError(f"controller = {type(law).__name__}: no compiled kernel is registered for it "
                             "(forcekit.control.register_kernel); use engine='python'")
    if entry.builtin:
        return entry.kind, no_user_kernel
    return entry.kind, user_kernel(entry.kernel)
