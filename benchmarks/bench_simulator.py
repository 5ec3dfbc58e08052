"""Speed benchmarks of the forcekit simulator (single runs and parameter sweeps).

Every timing is the best of several repeats with ``time.perf_counter`` and is
printed as a RATIO against a baseline run side by side in the same process, so
the numbers stay comparable on a shared, noisy machine.  Nothing here asserts.

Case: the fig 5.4 run of Henriksson 2000 (IRB2000 joint 1, eq. 4.7; PI impedance
control (5.4) with K = 5, D = 1, Kc = 0.02, Ti = 2, |u| <= 0.6 Nm; one-sided
contact spring (5.1), k = 5 N/rad, load torque 0.006 F on the arm (the scenarios' lever); surface at
7 rad, reference 10 rad; Ts = 5 ms, 5 s = 1000 controller steps).

Section 4 times the per-call cost of ``simulate()`` of a short (0.5 s) run: the median of
1,000 calls timed one by one (interleaved with the kernel alone), with the load average.

Section 2 times the batch (10,000 rows x 5 s) against a vectorised NumPy loop in
interleaved rounds (medians), with peak memory, the load average and its scaling in rows and
in duration.

Run:  PYTHONPATH=src python benchmarks/bench_simulator.py [--skip-cold] [--only-setup] [--only-batch]
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime
import os
import time

# One BLAS thread unless the caller chose otherwise (set before numpy/scipy load
# OpenBLAS).  The matrices here are 4x4 to 7x7: a second BLAS thread buys nothing,
# and on a busy 2-core machine its hand-offs made scipy's expm (and so the
# Python engine) vary by up to 50x between repeats.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import platform

import control
import numba
import numpy as np
import scipy
from rich.console import Console
from rich.table import Table
from scipy.integrate import solve_ivp

from forcekit.control import ImpedanceController
from forcekit.control._measurement import M_F, M_Q, M_R, M_SIZE, M_T
from forcekit.models import ContactSpring, irb2000_joint1
from forcekit.simulation import simulate, simulate_batch

MODEL = irb2000_joint1()
CTRL = ImpedanceController(K=5, D=1, Kc=0.02, Ti=2.0, torque_limit=0.6)
CONTACT = ContactSpring(k=5, lever_arm=0.006)
CASE = dict(duration=5.0, reference=10.0, contact=CONTACT, surface=7.0)
XR, XC, TS = 10.0, 7.0, CTRL.Ts
N_STEPS = round(CASE["duration"] / TS)  # 1000 controller steps
K_GRID, D_GRID = np.linspace(0.5, 10.0, 100), np.linspace(0.2, 3.0, 100)
from _harness import best_of, cold_run, cpu_name, python_peak, ratio_text, rss_mib  # noqa: E402

console = Console(width=120, highlight=False, markup=False)


def header():
    """Machine, versions and date."""
    cpu = cpu_name()
    console.print(f"forcekit simulator benchmarks, {datetime.datetime.now().astimezone():%Y-%m-%d %H:%M %Z}")
    console.print(f"machine: {os.cpu_count()} cores ({len(os.sched_getaffinity(0))} usable), {cpu}; "
                  f"numba threads {numba.get_num_threads()}, "
                  f"OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS')}")
    console.print(f"Python {platform.python_version()}, numpy {np.__version__}, scipy {scipy.__version__}, "
                  f"numba {numba.__version__}, control {control.__version__}\n")


# --- warm-up ------------------------------------------------------------------

_COLD_SNIPPET = """
import time; t0 = time.perf_counter()
import sys; sys.path.insert(0, {src!r}); sys.path.insert(0, {here!r})
import bench_simulator as b
t1 = time.perf_counter(); b.simulate(b.MODEL, b.CTRL, **b.CASE)
t2 = time.perf_counter(); b.simulate_batch(b.MODEL, b.CTRL, params={{"K": [1.0, 2.0]}}, **b.CASE)
t3 = time.perf_counter(); print(t1 - t0, t2 - t1, t3 - t2)
"""


def warm_up(cold: bool):
    """First calls in this process (numba cache on disk) and, optionally, with an empty cache."""
    rows = []
    t, _ = best_of(lambda: simulate(MODEL, CTRL, **CASE), 1)
    rows.append(("first simulate() in this process (disk cache)", t))
    t, _ = best_of(lambda: simulate_batch(MODEL, CTRL, params={"K": [1.0, 2.0]}, **CASE), 1)
    rows.append(("first simulate_batch() in this process (disk cache)", t))
    if cold:  # a fresh interpreter with an empty numba cache: the real compile time
        imp, single, batch = cold_run(_COLD_SNIPPET)
        rows += [("imports in a fresh interpreter (numba, scipy, control, forcekit)", imp),
                 ("compile + first simulate(), empty numba cache", single),
                 ("compile + first simulate_batch(), empty numba cache", batch)]
    table = Table(title="Warm-up (not included in any timing below)")
    table.add_column("what"), table.add_column("time (s)", justify="right")
    for name, t in rows:
        table.add_row(name, f"{t:.3f}")
    console.print(table)


# --- baselines of the single run ---------------------------------------------

def zoh_modes():
    """Exact ZOH (python-control ``sample_system``) of the plant per contact mode.

    Inputs of both sampled systems: [u, load], the load entering as
    ``lever_arm * B_load * load``; mode 1 adds the spring k x3 to A and takes
    load = -k xc, so that lever_arm * B_load * (k x3 - k xc) is the contact torque.
    """
    A, B, Bl = np.asarray(MODEL.A), np.asarray(MODEL.B), np.asarray(MODEL.B_load)
    g, k = CONTACT.lever_arm, CONTACT.k
    A1 = A + g * k * np.outer(Bl, [0.0, 0.0, 1.0, 0.0])
    Bw = np.column_stack([B, g * Bl])
    out = []
    for Am in (A, A1):
        d = control.sample_system(control.ss(Am, Bw, np.eye(4), 0), TS, method="zoh")
        out.append((np.asarray(d.A), np.asarray(d.B)))
    return out


def impedance_law():
    """The PI impedance law (5.4) written independently in plain Python.

    Returns ``(output(s, q, F, r), update(s, q, F, r), s0)`` for the state
    s = [integral, derivative-filter state, previous error]: filtered derivative
    s/(Tf s + 1) discretised ramp-invariantly (first-order hold, as forcekit's
    laws), forward-Euler integral, saturation and back-calculation anti-windup.
    """
    c = CTRL
    tf, umax = c.derivative_time_constant, c.torque_limit
    tt = c.tracking_time if c.tracking_time is not None else c.Ti
    ad = np.exp(-TS / tf)
    bd = 1.0 - (tf / TS) * (1.0 - ad)

    def terms(s, q, F, r):
        e = r - q
        xf = ad * s[1] + (1 - ad) * s[2] + bd * (e - s[2])
        yi = c.K * e + c.D * (e - xf) / tf - F
        v = c.Kc * yi + s[0]
        return e, xf, yi, v, min(max(v, -umax), umax)

    def output(s, q, F, r):
        return terms(s, q, F, r)[4]

    def update(s, q, F, r):
        e, xf, yi, v, u = terms(s, q, F, r)
        return np.array([s[0] + TS * c.Kc / c.Ti * yi + TS / tt * (u - v), xf, e])

    return output, update, np.array([0.0, XR, XR])  # filter at e(0) = xr - x1(0): no derivative kick


def build_control_loop():
    """Discrete nlsys plant (mode chosen from x3 at the sample) + nlsys controller, interconnected."""
    (P0, G0), (P1, G1) = zoh_modes()
    k = CONTACT.k
    output, update, s0 = impedance_law()

    def plant_upd(t, x, u, params):
        if x[2] > XC:  # in contact at the sample: the switch is rounded to the grid
            return P1 @ x + G1 @ np.array([u[0], -k * XC])
        return P0 @ x + G0[:, 0] * u[0]

    def plant_out(t, x, u, params):
        return np.array([x[0], k * max(x[2] - XC, 0.0)])

    plant = control.nlsys(plant_upd, plant_out, inputs=["u"], outputs=["q", "F"], states=4,
                          dt=TS, name="plant")
    ctrl = control.nlsys(lambda t, s, y, p: update(s, y[1], y[2], y[0]),
                         lambda t, s, y, p: np.array([output(s, y[1], y[2], y[0])]),
                         inputs=["r", "q", "F"], outputs=["u"], states=3, dt=TS, name="ctrl")
    loop = control.interconnect([plant, ctrl], inplist=["r"], outlist=["q", "F", "u"])
    return loop, np.concatenate([np.zeros(4), s0])


def run_control(loop, x0):
    """One input_output_response over the 1001 samples; the plant's final state."""
    T = np.arange(N_STEPS + 1) * TS
    return control.input_output_response(loop, T, XR, X0=x0).states[:4, -1]


def run_solve_ivp():
    """Continuous plant by solve_ivp between samples, forcekit's controller ``step`` in Python."""
    A, B, Bl = np.asarray(MODEL.A), np.asarray(MODEL.B), np.asarray(MODEL.B_load)
    gBl, k = CONTACT.lever_arm * Bl, CONTACT.k

    def rhs(t, x, u):
        return A @ x + B * u + gBl * (k * max(x[2] - XC, 0.0))

    x = np.zeros(4)
    state = CTRL.initial_state(0.0, XR)
    m = np.full(M_SIZE, np.nan)  # the true-state slots stay NaN: the law does not read them
    for kk in range(N_STEPS):
        t = kk * TS
        m[M_T], m[M_Q], m[M_F], m[M_R] = t, x[0], k * max(x[2] - XC, 0.0), XR
        u = CTRL.step(state, m)
        x = solve_ivp(rhs, (t, t + TS), x, method="RK45", rtol=1e-8, atol=1e-10, args=(u,)).y[:, -1]
    return x


def bench_single():
    """Section 1: one 5 s fig 5.4 run, forcekit compiled engine against the baselines."""
    loop, x0 = build_control_loop()
    cases = [  # (label, call, repeats, final state of the result, target)
        ("forcekit simulate, compiled", lambda: simulate(MODEL, CTRL, **CASE), 50,
         lambda r: r.x[-1], "~1 µs/step"),
        ("forcekit engine='python'", lambda: simulate(MODEL, CTRL, engine="python", **CASE), 5,
         lambda r: r.x[-1], "(info)"),
        ("control input_output_response", lambda: run_control(loop, x0), 3, lambda x: x, ">= 100x"),
        ("scipy solve_ivp RK45 per sample", run_solve_ivp, 3, lambda x: x, ">= 10x"),
    ]
    lines = []
    for label, call, repeats, final, target in cases:
        t, out = best_of(call, repeats)
        lines.append((label, t, final(out), python_peak(call), target))
    t_fk, x_fk = lines[0][1], lines[0][2]
    r = simulate(MODEL, CTRL, **CASE)
    table = Table(title=f"1. Single 5 s fig5.4 run (K=5, D=1): {N_STEPS} controller steps, "
                        f"{len(r.events)} contact switch at t = {r.events[0, 0]:.4f} s")
    for col in ("implementation", "ms/run", "µs/step", "forcekit is", "target", "max|dx_end|", "py peak MiB"):
        table.add_column(col, justify="left" if col == "implementation" else "right")
    for i, (label, t, x, peak, target) in enumerate(lines):
        table.add_row(label, f"{1e3 * t:.3f}", f"{1e6 * t / N_STEPS:.2f}",
                      "-" if i == 0 else ratio_text(t, t_fk), target,
                      "-" if i == 0 else f"{np.max(np.abs(x - x_fk)):.1e}", f"{peak:.2f}")
    console.print(table)
    console.print(f"max|dx_end|: largest difference of the final state [phi1, w1, phi2, w2] from forcekit's "
                  f"{np.array2string(x_fk, precision=5)}.")
    console.print("input_output_response picks the contact mode from x3 at each sample (the switch is "
                  "rounded to the 5 ms grid, less work than forcekit's event location), so it agrees only "
                  "loosely; building its systems is not timed.")
    t_one, _ = best_of(lambda: simulate(MODEL, CTRL, **{**CASE, "duration": TS}), 50)
    console.print(f"fixed cost of a simulate() call (a 1-step run): {1e6 * t_one:.0f} µs; marginal cost "
                  f"per controller step: {1e6 * (t_fk - t_one) / (N_STEPS - 1):.3f} µs")
    console.print(f"process peak RSS so far: {rss_mib():.0f} MiB\n")


# --- the batch ----------------------------------------------------------------

def numpy_loop(K, D):
    """The same closed loop vectorised over rows with NumPy: exact ZOH, mode at each sample, no events.

    The rows are columns of Z = [x; u; 1] (6 x N), so one sample of either mode is
    one small matrix product [Phi_m, Gam_m u-column, load_m] @ Z.
    """
    (P0, G0), (P1, G1) = zoh_modes()
    c, k = CTRL, CONTACT.k
    tf, ad = c.derivative_time_constant, np.exp(-TS / c.derivative_time_constant)
    bd = 1.0 - (tf / TS) * (1.0 - ad)  # ramp-invariant filtered derivative, as forcekit's laws
    aw = TS / (c.tracking_time if c.tracking_time is not None else c.Ti)
    M0 = np.column_stack([P0, G0[:, 0], np.zeros(4)])
    M1 = np.column_stack([P1, G1[:, 0], -k * XC * G1[:, 1]])
    Z = np.zeros((6, K.size))
    Z[5] = 1.0
    integ, xf, ep = np.zeros(K.size), np.full(K.size, XR), np.full(K.size, XR)
    for _ in range(N_STEPS):
        pen = Z[2] - XC
        e = XR - Z[0]
        xf = ad * xf + (1 - ad) * ep + bd * (e - ep)
        ep = e
        yi = K * e + D * (e - xf) / tf - k * np.maximum(pen, 0.0)
        v = c.Kc * yi + integ
        u = np.clip(v, -c.torque_limit, c.torque_limit)
        integ += TS * c.Kc / c.Ti * yi + aw * (u - v)
        Z[4] = u
        Z[:4] = np.where(pen > 0.0, M1 @ Z, M0 @ Z)
    return Z[:4].T.copy()


def _interleaved(cases, rounds):
    """Median seconds of each case over ``rounds`` rounds that run every case once, in turn.

    A burst of load on the shared machine then falls on all the cases alike.
    """
    times = {label: [] for label, _ in cases}
    for _ in range(rounds):
        for label, call in cases:
            t0 = time.perf_counter()
            call()
            times[label].append(time.perf_counter() - t0)
    return {label: float(np.median(t)) for label, t in times.items()}


def _with_threads(n, call):
    """``call`` run with ``n`` numba threads (the number restored after)."""
    def run():
        before = numba.get_num_threads()
        numba.set_num_threads(n)
        try:
            return call()
        finally:
            numba.set_num_threads(before)
    return run


def _general_loop(call):
    """``call`` with simulate_batch's blocked engine switched off (the rows one by one, as before)."""
    from forcekit.simulation import _batch

    def run():
        real = _batch._block_columns
        _batch._block_columns = lambda *a: None
        try:
            return call()
        finally:
            _batch._block_columns = real
    return run


def bench_batch(rounds: int = 7):
    """Section 2: 100 x 100 (K, D) grid, 5 s each, against a plain vectorised NumPy loop."""
    Kg, Dg = (a.ravel() for a in np.meshgrid(K_GRID, D_GRID, indexing="ij"))
    params = {"K": Kg, "D": Dg}
    fk = lambda: simulate_batch(MODEL, CTRL, params=params, **CASE)  # noqa: E731
    npl = lambda: numpy_loop(Kg, Dg)  # noqa: E731
    threads = numba.get_num_threads()
    cases = [(f"forcekit simulate_batch, {threads} threads", _with_threads(threads, fk)),
             ("forcekit simulate_batch, 1 thread", _with_threads(1, fk)),
             ("NumPy loop, no events, 1 core", npl),
             (f"forcekit general loop (rows one by one), {threads} threads",
              _with_threads(threads, _general_loop(fk)))]
    outputs, peaks, rss = {}, {}, {}
    for label, call in cases:   # warm-up, results, memory: untimed
        r0 = rss_mib()
        outputs[label] = call()
        peaks[label] = python_peak(call)
        rss[label] = rss_mib() - r0
    load0 = os.getloadavg()
    med = _interleaved(cases, rounds)
    load1 = os.getloadavg()
    label_fk, label_np = cases[0][0], cases[2][0]
    b, X_np = outputs[label_fk], outputs[label_np]
    t_fk, t_np = med[label_fk], med[label_np]
    rows = Kg.size * N_STEPS
    table = Table(title=f"2. Batch: {Kg.size:,} parameter sets (K in [0.5, 10], D in [0.2, 3]) x 5 s, "
                        f"{int(b.switches.sum()):,} located contact switches, {int(b.ok.sum()):,} rows ok; "
                        f"medians of {rounds} interleaved rounds")
    for col in ("implementation", "time (s)", "ns/row-step", "vs NumPy loop", "target",
                "py peak MiB", "RSS growth MiB"):
        table.add_column(col, justify="left" if col == "implementation" else "right")
    for i, (label, _) in enumerate(cases):
        t = med[label]
        target = "<= 1 s, >= 1.5x" if i == 0 else ""
        table.add_row(label, f"{t:.3f}", f"{1e9 * t / rows:.1f}",
                      "-" if label == label_np else ratio_text(t_np, t), target,
                      f"{peaks[label]:.1f}", f"{rss[label]:.0f}")
    console.print(table)
    console.print(f"NumPy loop / simulate_batch ({threads} threads): {t_np / t_fk:.2f}x; load average "
                  f"(1, 5, 15 min) before {load0[0]:.2f} {load0[1]:.2f} {load0[2]:.2f}, after "
                  f"{load1[0]:.2f} {load1[1]:.2f} {load1[2]:.2f}")
    console.print("py peak: tracemalloc peak of one untimed call (arrays made in compiled code not "
                  "included); RSS growth: rise of the process peak RSS during that first call (0 once an "
                  "earlier step reached a higher peak).")
    same_general = all(np.array_equal(getattr(b, f), getattr(outputs[cases[3][0]], f), equal_nan=True)
                       for f in ("final_state", "final_force", "max_force", "switches", "status", "t_end"))
    dx = np.abs(X_np - b.final_state)
    console.print(f"blocked engine == general loop bit for bit: {same_general}; NumPy loop vs batch final "
                  f"states: max |diff| {dx.max():.1e} (mode at the sample vs located switch); process peak "
                  f"RSS so far {rss_mib():.0f} MiB")
    rng = np.random.default_rng(2000)
    same = 0
    for i in rng.choice(Kg.size, 5, replace=False):
        r = simulate(MODEL, dataclasses.replace(CTRL, K=float(Kg[i]), D=float(Dg[i])), **CASE)
        eq = (np.array_equal(r.x[-1], b.final_state[i]) and r.force[-1] == b.final_force[i]
              and len(r.events) == b.switches[i])
        same += eq
        console.print(f"  row {i:5d} (K={Kg[i]:.3f}, D={Dg[i]:.3f}): batch == simulate() "
                      f"{'exactly' if eq else 'NOT exactly'} (max |dx| "
                      f"{np.max(np.abs(r.x[-1] - b.final_state[i])):.1e})")
    console.print(f"{same} of 5 random rows equal their single simulate() run bit for bit")
    bench_batch_scaling(Kg, Dg, threads)


def bench_batch_scaling(Kg, Dg, threads, rounds: int = 5):
    """Time per row-step over rows (1k-10k at 5 s) and over duration (1-5 s at 10k rows).

    Each shape runs twice: the fig 5.4 case (each row reaches the surface about once, near
    t = 0.54 s, so the located switches grow with the rows but not with the duration) and the
    same contact with lever arm 0 (the force is measured but does not act on the arm: no
    switches to locate), which shows the loop's own cost per row-step.
    """
    shapes = [(n, 5.0) for n in (1000, 2000, 5000, 10000)] + [(10000, d) for d in (1.0, 2.5)]
    free = dataclasses.replace(CONTACT, lever_arm=0.0)
    cases = []
    for n, duration in shapes:
        # rows spread over the whole grid
        pick = np.linspace(0, Kg.size - 1, n).round().astype(int)
        params = {"K": Kg[pick], "D": Dg[pick]}
        for events in (True, False):
            case = {**CASE, "duration": duration, **({} if events else {"contact": free})}
            cases.append(((n, duration, events), lambda params=params, case=case: simulate_batch(
                MODEL, CTRL, params=params, **case)))
    switches = {key: int(call().switches.sum()) for key, call in cases}
    load0 = os.getloadavg()
    med = _interleaved(cases, rounds)
    load1 = os.getloadavg()
    table = Table(title=f"2b. Batch scaling ({threads} threads, medians of {rounds} interleaved rounds)")
    for col in ("rows", "duration (s)", "row-steps", "switches", "time (s)", "ns/row-step",
                "no switches: time (s)", "ns/row-step", "µs/switch"):
        table.add_column(col, justify="right")
    for n, duration in shapes:
        steps = n * round(duration / TS)
        t_on, t_off = med[(n, duration, True)], med[(n, duration, False)]
        sw = switches[(n, duration, True)]
        table.add_row(f"{n:,}", f"{duration:g}", f"{steps:,}", f"{sw:,}", f"{t_on:.4f}",
                      f"{1e9 * t_on / steps:.1f}", f"{t_off:.4f}", f"{1e9 * t_off / steps:.1f}",
                      f"{1e6 * (t_on - t_off) / max(sw, 1):.2f}")
    console.print(table)

    def slope(keys, x):
        return np.polyfit(np.log(x), np.log([med[k] for k in keys]), 1)[0]

    rows_n, durations = (1000, 2000, 5000, 10000), (1.0, 2.5, 5.0)
    console.print(
        "log-log slope of time (1 = linear): over rows "
        f"{slope([(n, 5.0, True) for n in rows_n], rows_n):.2f} with switches, "
        f"{slope([(n, 5.0, False) for n in rows_n], rows_n):.2f} without; over duration "
        f"{slope([(10000, d, True) for d in durations], durations):.2f} with switches (their number "
        f"does not grow with it), {slope([(10000, d, False) for d in durations], durations):.2f} without; "
        f"load average before {load0[0]:.2f}, after {load1[0]:.2f}\n")


def bench_friction():
    """Section 3: the fig 5.4 run with the stick-slip friction of Fig 7.3, both engines."""
    from forcekit.models import JointFriction

    fr = JointFriction(coulomb=0.1, static=0.3)
    case = {**CASE, "duration": 20.0, "friction": fr}
    t_c, fast = best_of(lambda: simulate(MODEL, CTRL, **case), 20)
    t_p, slow = best_of(lambda: simulate(MODEL, CTRL, engine="python", **case), 3)
    n = round(20.0 / TS)
    table = Table(title="3. 20 s fig5.4 run with stick-slip friction (Fc = 0.1, Fs = 0.3 Nm)")
    for col in ("engine", "ms/run", "µs/step", "compiled is", "max|dx| over the run"):
        table.add_column(col, justify="left" if col == "engine" else "right")
    table.add_row("compiled", f"{1e3 * t_c:.2f}", f"{1e6 * t_c / n:.2f}", "-", "-")
    table.add_row("python (PlantStepper)", f"{1e3 * t_p:.1f}", f"{1e6 * t_p / n:.1f}",
                  ratio_text(t_p, t_c), f"{np.max(np.abs(fast.x - slow.x)):.1e}")
    console.print(table)
    stuck = int(np.sum(slow.x[1:, 1] == 0))
    console.print(f"the motor is stuck at {stuck} of {n} samples; stick-slip switches are bracketed by "
                  "bisection on the exact solution (compiled) or brentq (python)\n")


def _per_call_medians(cases, calls: int, rounds: int = 10):
    """Median seconds per call of each case, over ``calls`` calls timed one by one, interleaved.

    Each round runs every case ``calls // rounds`` times in turn, so that a burst of load
    on the shared machine falls on all of them alike.
    """
    times = {label: [] for label, _ in cases}
    per_round = calls // rounds
    clock = time.perf_counter
    for _ in range(rounds):
        for label, call in cases:
            out = times[label]
            for _ in range(per_round):
                t0 = clock()
                call()
                out.append(clock() - t0)
    return {label: float(np.median(t)) for label, t in times.items()}


def bench_setup():
    """Section 4: the per-call cost of simulate() of a short (0.5 s) run, beside the kernel alone."""
    from forcekit.simulation import World, clear_plan_cache, plan, prepare
    from forcekit.simulation import _kernel, _simulator

    duration = 0.5
    world = World(MODEL, contact=CONTACT, surface=XC)
    short = dict(duration=duration, reference=XR)
    first = simulate(world, CTRL, **short)
    compiled = plan(world, CTRL, **short)
    compiled.run()
    # the kernel alone: the compiled loop on prepared arrays, through numba's dispatcher
    run = prepare(world, TS, duration=duration, reference=XR)
    captured = []
    real_core = _kernel.run_core
    # (the loop writes the final plant and controller states back: keep the starting ones)
    _kernel.run_core = lambda *a: captured.append((a, a[3].copy(), a[13].copy())) or real_core(*a)
    try:
        _simulator._run_compiled(run, CTRL, 10_000)
    finally:
        _kernel.run_core = real_core
    args, x0, cs = list(captured[0][0]), captured[0][1], captured[0][2]

    def kernel_alone():
        args[3][:], args[13][:] = x0, cs   # the same start every call (it writes both back)
        real_core(*args)

    entry = compiled._entry   # the overload the plan resolved (None: it keeps dispatching)

    def kernel_resolved():
        args[3][:], args[13][:] = x0, cs
        (entry or real_core)(*args)

    def uncached():   # the plain path: no plan, no World and no step-matrix cache
        clear_plan_cache()
        _simulator._WORLDS.clear()
        return simulate(MODEL, CTRL, contact=CONTACT, surface=XC, **short)

    cases = [("simulate(world, ctrl, duration=0.5, reference=10)", lambda: simulate(world, CTRL, **short)),
             ("simulate(model, ctrl, contact=..., surface=7, ...)",
              lambda: simulate(MODEL, CTRL, contact=CONTACT, surface=XC, **short)),
             ("plan(world, ctrl, ...).run()", compiled.run),
             ("kernel alone (run_core, dispatcher)", kernel_alone),
             ("kernel alone (run_core, resolved overload)", kernel_resolved),
             ("uncached set-up + run (the old per-call path)", uncached)]
    for _, call in cases:
        call()
    load0 = os.getloadavg()
    med = _per_call_medians(cases, 1000)
    load1 = os.getloadavg()
    same = all(np.array_equal(getattr(first, f), getattr(simulate(world, CTRL, **short), f), equal_nan=True)
               for f in ("x", "u", "force", "events"))
    n = round(duration / TS)
    t_kernel = med["kernel alone (run_core, dispatcher)"]
    table = Table(title=f"4. Per-call cost of simulate() of a {duration} s run ({n} controller steps, one "
                        "located contact switch): median of 1,000 calls after the first")
    for col in ("call", "µs/call", "vs kernel alone", "target"):
        table.add_column(col, justify="left" if col == "call" else "right")
    for label, t in med.items():
        target = "< 80 µs" if label.startswith("simulate(") else ""
        table.add_row(label, f"{1e6 * t:.1f}", f"{t / t_kernel:.2f}x", target)
    console.print(table)
    console.print(f"load average (1, 5, 15 min) before {load0[0]:.2f} {load0[1]:.2f} {load0[2]:.2f}, after "
                  f"{load1[0]:.2f} {load1[1]:.2f} {load1[2]:.2f}; cached result == first call bit for bit: "
                  f"{same}")
    console.print("The plan resolves the kernel's compiled overload once, so a cached call skips numba's "
                  "per-argument type dispatch (37 arguments) that the kernel-alone line still pays.\n")


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--skip-cold", action="store_true",
                    help="skip the compile time with an empty numba cache (a ~15 s subprocess)")
    ap.add_argument("--only-setup", action="store_true", help="run section 4 (per-call set-up) only")
    ap.add_argument("--only-batch", action="store_true", help="run section 2 (batch) only")
    args = ap.parse_args()
    header()
    if args.only_setup:
        bench_setup()
        return
    if args.only_batch:
        bench_batch()
        return
    warm_up(cold=not args.skip_cold)
    bench_single()
    bench_batch()
    bench_friction()
    bench_setup()


if __name__ == "__main__":
    main()
