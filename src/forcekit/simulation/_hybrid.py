"""One sample of the hybrid plant, written once for both engines: modes, guards, events.

The plant between events is linear with held inputs ``w = [u_eff, -(k xc + c xc'),
F_ext]`` (see :mod:`._plan`); its modes are the contact's (free, pushing) and,
with :class:`~forcekit.models.JointFriction`, the motor's (slipping with a sign,
or stuck).  Each internal step is propagated exactly in the current mode; when a
guard (a witness function of :mod:`forcekit.models.hybrid`, declared once with
its direction) is triggered at the end, the earliest switch is located by
:func:`locate_switch` on the exact solution, the mode switches there, and the
propagation goes on from just past the root.

Every function here is plain numeric code (scalars and arrays in, no Python
objects): the Python engine (:class:`._stepper.PlantStepper`) calls it as it
is, the compiled engine (:mod:`._kernel`) calls its twin compiled from this
source (:func:`forcekit._core.jit.twin`), so both engines share one semantics:
one chatter limit (:data:`CHATTER_LIMIT`), one root finder, one rounding rule
(the sensors', :func:`forcekit.models.hybrid.quantise`).

References
----------
Drake, ``systems::WitnessFunction`` (guards with a direction, isolated by root
finding); D. Karnopp, ASME J. Dyn. Syst. Meas. Control 107(1), 1985 (stick-slip);
M. Dowell, P. Jarratt, "A modified regula falsi method for computing the root of
an equation", BIT 11, 1971 (the Illinois method).
"""

from __future__ import annotations

import math

import numpy as np

from .._core.expm import expm_scaled
from .._core.jit import inline
from ._series import SERIES_TERMS, series_at, series_propagate, series_terms
from ..models.hybrid import (
    CONTACT_GUARD_DIRECTION,
    CROSSES_ZERO,
    MOTOR_GUARD_DIRECTION,
    contact_guard,
    initial_motor_mode,
    motor_guard,
    switch_motor,
)

__all__ = ["CHATTER_LIMIT", "OK", "DIVERGED", "CHATTER", "advance_sample", "start_sample",
           "whole_step", "resolve_step", "locate_switch"]

#: Run status codes (both engines).
OK, DIVERGED, CHATTER = 0, 1, 2
#: Most mode switches (contact and stick-slip together) in one internal step; more is chattering.
CHATTER_LIMIT = 64
#: Width (a fraction of the internal step) to which a switch is bracketed.
ROOT_TOLERANCE = 4e-12
#: Most iterations of the root finder.
ROOT_ITERATIONS = 100
#: The guards :func:`witness` evaluates.
CONTACT, MOTOR = 0, 1


@inline
def at(a, i):
    """Sample ``i`` of a sampled signal; a length-1 array is a constant."""
    return a[i] if a.shape[0] > 1 else a[0]


@inline
def step_full(Phi, Gam, mode, x, w, out):
    """out = Phi[mode] x + Gam[mode] w: one whole internal step with the precomputed matrices.

    Inlined in the compiled loop (its array arguments cost no reference counts
    there: see :func:`forcekit._core.jit.alias_free_pipeline`).
    """
    n = x.shape[0]
    for i in range(n):
        acc = 0.0
        for j in range(n):
            acc += Phi[mode, i, j] * x[j]
        for j in range(w.shape[0]):
            acc += Gam[mode, i, j] * w[j]
        out[i] = acc


def propagate(Maug, x, w, tau, out):
    """out = x(tau) from x under the held inputs w, by the augmented exponential (Van Loan).

    The vector's Taylor series (:func:`._series.series_propagate`, one compiled routine
    for both engines) where it converges, else the scaled and squared matrix exponential.
    """
    if series_propagate(Maug, x, w, tau, out):
        return
    n = x.shape[0]
    T = expm_scaled(Maug, tau)
    for i in range(n):
        acc = 0.0
        for j in range(n):
            acc += T[i, j] * x[j]
        for j in range(w.shape[0]):
            acc += T[i, n + j] * w[j]
        out[i] = acc


@inline
def oriented(direction, mode, g):
    """A guard value as ``(value, triggered)``: value > 0 on the side of the current mode.

    CROSSES_ZERO guards define the mode (``g > 0`` is mode 1): any change is an
    event.  POSITIVE_THEN_NEGATIVE guards end the mode where ``g < 0``.
    """
    if direction == CROSSES_ZERO:
        if mode == 1:
            return g, not (g > 0.0)
        return -g, g > 0.0
    return g, g < 0.0


@inline
def witness(kind, mode, x, xc, xcd, c_over_k, fstate, fpar, hold_row, u):
    """The contact's (``kind`` CONTACT) or the motor's (MOTOR) guard at x, as :func:`oriented`."""
    if kind == CONTACT:
        return oriented(CONTACT_GUARD_DIRECTION, mode, contact_guard(x[2], x[3], xc, xcd, c_over_k))
    return oriented(MOTOR_GUARD_DIRECTION, mode,
                    motor_guard(fstate[1], fstate[2], fpar[2], hold_row, x, u))


def locate_switch(kind, mode, M, x, w, tau_end, xe, tol, xc, xcd, c_over_k, fstate, fpar,
                  hold_row, u, xb, xm):
    """The first time in (0, tau_end] where guard ``kind`` triggers, bracketed to ``tol``.

    The guard holds at ``x`` (time 0) and is triggered at ``xe`` (``tau_end``).
    Illinois regula falsi on the exact solution (secant points kept ``tol/2``
    inside the bracket, so it closes from both sides; a bisection when three
    points leave it over half as wide).  Returns the bracket's right end ``b``
    (the guard triggered there) and writes ``x(b)`` into ``xb``; ``xm`` is
    scratch.  One root finder for every guard of both engines.
    """
    a, b = 0.0, tau_end
    # the exact solution over the bracket as one series in t / tau_end, its terms computed
    # once: each iterate then costs a polynomial, not a propagation (else: propagate)
    terms = np.empty((SERIES_TERMS + 1, x.shape[0]))
    n_terms = series_terms(M, x, w, tau_end, terms)
    va, _ = witness(kind, mode, x, xc, xcd, c_over_k, fstate, fpar, hold_row, u)
    vb, _ = witness(kind, mode, xe, xc, xcd, c_over_k, fstate, fpar, hold_row, u)
    for i in range(x.shape[0]):
        xb[i] = xe[i]
    side = 0
    slow = 0
    for _ in range(ROOT_ITERATIONS):
        width = b - a
        if width <= tol:
            break
        if slow >= 3 or not (va > vb):
            t = 0.5 * (a + b)
            slow = 0
        else:
            t = a + width * (va / (va - vb))
        t = min(max(t, a + 0.5 * tol), b - 0.5 * tol)
        if n_terms > 0:
            series_at(terms, n_terms, t / tau_end, xm)
        else:
            propagate(M, x, w, t, xm)
        v, triggered = witness(kind, mode, xm, xc, xcd, c_over_k, fstate, fpar, hold_row, u)
        if triggered:
            b, vb = t, v
            for i in range(x.shape[0]):
                xb[i] = xm[i]
            if side == 1:
                va *= 0.5          # Illinois: the stale end's value halved
            side = 1
        else:
            a, va = t, v
            if side == -1:
                vb *= 0.5
            side = -1
        slow = slow + 1 if b - a > 0.5 * width else 0
    return b


@inline
def record(events, n, t, value):
    """Keep event ``n`` (time, value) if there is room; the count goes on regardless."""
    if n < events.shape[0]:
        events[n, 0] = t
        events[n, 1] = value
    return n + 1


@inline
def motor_mode(fstate):
    """The motor mode as one number: 0 stuck, +1/-1 slipping."""
    return 0.0 if fstate[1] != 0.0 else fstate[2]


@inline
def start_sample(fpar, hold_row, fstate, x, u):
    """Whether friction is on; the motor mode decided at the first step (``fstate`` updated)."""
    friction = fpar[0] != 0.0
    if friction and fstate[0] == 0.0:
        stuck0, sign0 = initial_motor_mode(fpar[2], hold_row, x, u)
        fstate[0], fstate[1], fstate[2] = 1.0, stuck0, sign0
    return friction


@inline
def modes_and_inputs(x, u, xc, xcd, k_c, c_c, c_over_k, friction, fstate, fpar, w):
    """The contact mode and whether the motor is stuck at ``x``, and the held inputs ``w[0:2]``.

    ``w[0]`` is the torque (less the Coulomb friction while slipping), ``w[1]``
    the spring's surface term ``-(k xc + c xc')`` in contact (0 when free).
    Returns ``(mode, stuck)``.
    """
    mode = 1 if contact_guard(x[2], x[3], xc, xcd, c_over_k) > 0.0 else 0
    stuck = friction and fstate[1] != 0.0
    if friction and not stuck:
        w[0] = u - fpar[1] * fstate[2]       # Coulomb friction offsets the torque
    else:
        w[0] = u
    w[1] = -(k_c * xc + c_c * xcd) if mode == 1 else 0.0
    return mode, stuck



@inline
def whole_step(Phi, Gam, Phi_s, Gam_s, x, u, j, h, k_c, c_c, c_over_k, locate, friction, xc_a,
               xcd_a, fext_a, fpar, hold_row, fstate, w, xe):
    """Internal step ``j`` as one whole step without an event, if it is one: returns whether not.

    The hot path of both engines: the mode from the guards at the start, the
    inputs ``w``, :func:`step_full` with the mode's precomputed matrices (3-D,
    indexed here by the mode: no view per step) into ``xe``, and the guards at
    the end.  When no guard triggers, ``x`` takes ``xe`` and the answer is
    False; otherwise (also when the motor's guard is already below zero at the
    start) ``x`` and ``fstate`` are left as they were and the answer is True:
    :func:`resolve_step` then takes the step from its start.
    """
    if friction and motor_guard(fstate[1], fstate[2], fpar[2], hold_row, x, u) < 0.0:
        return True
    xc, xcd = at(xc_a, j), at(xcd_a, j)
    w[2] = at(fext_a, j)
    mode, stuck = modes_and_inputs(x, u, xc, xcd, k_c, c_c, c_over_k, friction, fstate, fpar, w)
    if stuck:
        step_full(Phi_s, Gam_s, mode, x, w, xe)
    else:
        step_full(Phi, Gam, mode, x, w, xe)
    # the guards at the end of the step (directions: the contact's mode changed, the
    # motor's guard below zero)
    if locate and (1 if contact_guard(xe[2], xe[3], xc, xcd, c_over_k) > 0.0 else 0) != mode:
        return True
    if friction and motor_guard(fstate[1], fstate[2], fpar[2], hold_row, xe, u) < 0.0:
        return True
    for i in range(x.shape[0]):
        x[i] = xe[i]
    return False


def resolve_step(Phi, Gam, Maug, Phi_s, Gam_s, Maug_s, x, u, j, h, k_c, c_c, c_over_k, locate,
                 friction, xc_a, xcd_a, fext_a, fpar, hold_row, fstate, events, n_ev, fevents,
                 n_fev, w, xe, xm, xb, xt):
    """Internal step ``j`` from its start, with its events: switches, root finding, chatter.

    Called where :func:`whole_step` found an event (rarely: its call's cost
    does not matter).  Each pass propagates the rest of the step in the current
    mode; where guards trigger, the earliest switch is located
    (:func:`locate_switch`), every guard triggered there changes its mode, and
    the next pass goes on from the switch.  Arguments as :func:`advance_sample`.

    Returns ``(done, n_ev, n_fev)``: ``done`` False when more than
    :data:`CHATTER_LIMIT` switches piled up in the step.
    """
    tol = ROOT_TOLERANCE * h
    n = x.shape[0]
    xc, xcd = at(xc_a, j), at(xcd_a, j)
    w[2] = at(fext_a, j)
    tau_left = h
    for _sw in range(CHATTER_LIMIT):
        t_now = j * h + (h - tau_left)
        if friction and motor_guard(fstate[1], fstate[2], fpar[2], hold_row, x, u) < 0.0:
            # the held torque breaks the motor away (or it no longer holds) at once
            stuck1, sign1 = switch_motor(fstate[1], fstate[2], fpar[2], hold_row, x, u)
            fstate[1], fstate[2] = stuck1, sign1
            n_fev = record(fevents, n_fev, t_now, motor_mode(fstate))
        mode, stuck = modes_and_inputs(x, u, xc, xcd, k_c, c_c, c_over_k, friction, fstate, fpar, w)
        if tau_left == h:                        # a whole step: the precomputed matrices
            if stuck:
                step_full(Phi_s, Gam_s, mode, x, w, xe)
            else:
                step_full(Phi, Gam, mode, x, w, xe)
        elif stuck:
            propagate(Maug_s[mode], x, w, tau_left, xe)
        else:
            propagate(Maug[mode], x, w, tau_left, xe)
        # the guards at the end of the step, as in whole_step
        contact_hit = locate and (1 if contact_guard(xe[2], xe[3], xc, xcd, c_over_k) > 0.0
                                  else 0) != mode
        motor_hit = friction and motor_guard(fstate[1], fstate[2], fpar[2], hold_row, xe, u) < 0.0
        if not contact_hit and not motor_hit:
            for i in range(n):
                x[i] = xe[i]
            return True, n_ev, n_fev
        M = Maug_s[mode] if stuck else Maug[mode]
        t_c = math.inf
        t_m = math.inf
        if contact_hit:
            t_c = locate_switch(CONTACT, mode, M, x, w, tau_left, xe, tol, xc, xcd, c_over_k,
                                fstate, fpar, hold_row, u, xb, xm)
        if motor_hit:
            t_m = locate_switch(MOTOR, mode, M, x, w, tau_left, xe, tol, xc, xcd, c_over_k,
                                fstate, fpar, hold_row, u, xt, xm)
        tau = t_c
        if t_m <= t_c:                           # the motor's switch comes first
            tau = t_m
            for i in range(n):
                xb[i] = xt[i]
        # every guard triggered at the switch changes its mode there
        if friction and motor_guard(fstate[1], fstate[2], fpar[2], hold_row, xb, u) < 0.0:
            stuck1, sign1 = switch_motor(fstate[1], fstate[2], fpar[2], hold_row, xb, u)
            fstate[1], fstate[2] = stuck1, sign1
            n_fev = record(fevents, n_fev, t_now + tau, motor_mode(fstate))
        if locate and (1 if contact_guard(xb[2], xb[3], xc, xcd, c_over_k) > 0.0 else 0) != mode:
            n_ev = record(events, n_ev, t_now + tau, 1.0 - mode)
        for i in range(n):
            x[i] = xb[i]
        tau_left -= tau
        if tau_left <= 1e-14 * h:
            return True, n_ev, n_fev
    return False, n_ev, n_fev


@inline
def advance_sample(Phi, Gam, Maug, Phi_s, Gam_s, Maug_s, x, u, j0, h, n_sub, k_c, c_c, c_over_k,
                   locate, xc_a, xcd_a, fext_a, fpar, hold_row, fstate, events, n_ev, fevents,
                   n_fev, w, xe, xm, xb, xt):
    """Advance ``x`` (in place) over the ``n_sub`` internal steps of one sample under torque ``u``.

    Parameters: the free/contact step matrices ``Phi, Gam`` and generators
    ``Maug`` (2 modes), their stuck-motor versions ``Phi_s, Gam_s, Maug_s``;
    the first internal step ``j0``, its length ``h``; the contact ``k_c, c_c``
    and whether its switches act on the plant (``locate``: lever arm != 0);
    the sampled surface ``xc_a, xcd_a`` and external force ``fext_a``;
    friction ``fpar = [on, Fc, Fs]`` with ``hold_row`` and the motor mode
    ``fstate = [decided, stuck, sign]`` (updated); the event tables
    ``events`` (time, new contact mode) and ``fevents`` (time, new motor mode)
    with their counts; scratch arrays ``w`` (3) and ``xe, xm, xb, xt`` (n).

    :func:`start_sample`, then each internal step is :func:`whole_step`, or,
    where it finds an event, :func:`resolve_step`.  The compiled loop
    (:mod:`._kernel`) inlines its twin (its pipeline drops the copies of the
    array arguments that inlining would otherwise reference-count each sample).

    Returns ``(status, n_ev, n_fev, t)``: OK and the sample's end, or CHATTER
    and the internal step where more than :data:`CHATTER_LIMIT` switches piled up.
    """
    friction = start_sample(fpar, hold_row, fstate, x, u)
    for jj in range(n_sub):
        j = j0 + jj
        if whole_step(Phi, Gam, Phi_s, Gam_s, x, u, j, h, k_c, c_c, c_over_k, locate, friction,
                      xc_a, xcd_a, fext_a, fpar, hold_row, fstate, w, xe):
            done, n_ev, n_fev = resolve_step(
                Phi, Gam, Maug, Phi_s, Gam_s, Maug_s, x, u, j, h, k_c, c_c, c_over_k, locate,
                friction, xc_a, xcd_a, fext_a, fpar, hold_row, fstate, events, n_ev, fevents,
                n_fev, w, xe, xm, xb, xt)
            if not done:
                return CHATTER, n_ev, n_fev, j * h
    return OK, n_ev, n_fev, (j0 + n_sub) * h
