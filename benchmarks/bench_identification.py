"""Speed benchmarks of forcekit's identification: ARMAX, grey-box PEM and IDIM-LS.

Every timing is the best of several repeats with ``time.perf_counter``, taken
after the imports and a warm-up, and is printed as a RATIO against a baseline
run side by side in the same process (the same data, the same start), so the
numbers stay comparable on a shared, noisy machine.  Nothing here asserts.

Cases (Henriksson 2000, sec. 4.2-4.4 and Appendix B; Janot et al. 2019):

* ARMAX [4 2 2 1] at 10 ms on the IRB2000 joint-one preset (eq. 4.7) under
  the thesis' PRBS (+-0.6 Nm, f_d = 20 Hz, 5 ms), exact open-loop response
  plus 1 mrad white output noise, every second sample kept, mean and linear
  trend removed (Appendix B.1), N = 1250 .. 20000 samples;
* grey-box continuous-time PEM (output error, physical parameters) of the
  physically consistent joint with the preset's transfer function, the same
  PRBS at 5 ms, N = 1250 .. 20000 samples, start values read off the data;
* IDIM-LS of the EMPS rigid joint (DATA_EMPS.mat, 24841 samples at 1 kHz) and
  of shortened and decimated records.

Run:  PYTHONPATH=src python benchmarks/bench_identification.py [--skip-cold] [--dlsim]
      [--thirdparty] [--thirdparty-python /path/to/other/env/bin/python]
"""

from __future__ import annotations

import argparse
import datetime
import os

# One BLAS thread unless the caller chose otherwise (set before numpy/scipy load
# OpenBLAS).  The dense matrices here are at most 8 columns wide: a second BLAS
# thread buys nothing on a busy 2-core machine and makes the times erratic.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import platform
import time
from pathlib import Path

import numba
import numpy as np
import scipy
from rich.console import Console
from rich.table import Table
from scipy import optimize, signal

import forcekit
from forcekit.identification import (ARMAX, IODataset, RigidJointIDIM, TwoMassPEM, initial_model,
                                     open_loop_response, prbs, simulate_two_mass)
from forcekit.models import TwoMassJoint, irb2000_joint1

EMPS = Path("/work/shared/data/emps/DATA_EMPS.mat")
SIZES = (1250, 2500, 5000, 10000, 20000)          # samples, ARMAX and grey-box PEM
ARMAX_ORDERS = (4, 2, 2, 1)                       # Appendix B.1: armax(zi, [4 2 2 1])
ARMAX_HEADLINE, PEM_HEADLINE = 10000, 5000        # the sizes of the targets
NOISE_STD = 1e-3                                  # rad, white noise on the motor angle
TS_DATA = 0.005                                   # the thesis' 5 ms
PRESET = irb2000_joint1()
JOINT = TwoMassJoint.from_transfer_parameters(PRESET.transfer_parameters())  # consistent
PHYSICAL = ("J1", "J2", "k", "d", "D1", "D2")
from _harness import best_of, cold_run, cpu_name, python_peak, ratio_text, rss_mib  # noqa: E402

console = Console(width=150, highlight=False, markup=False)


def slope(sizes, times):
    """Exponent p of time ~ N^p: least-squares line through (log N, log t)."""
    return float(np.polyfit(np.log(np.asarray(sizes, float)), np.log(np.asarray(times, float)), 1)[0])


def header():
    """Machine, versions and date."""
    load = ", ".join(f"{x:.2f}" for x in os.getloadavg())
    console.print(f"forcekit identification benchmarks, "
                  f"{datetime.datetime.now().astimezone():%Y-%m-%d %H:%M %Z}")
    console.print(f"machine: {os.cpu_count()} cores ({len(os.sched_getaffinity(0))} usable), "
                  f"{cpu_name()}; load average {load}; numba threads {numba.get_num_threads()}, "
                  f"OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS')}")
    console.print(f"Python {platform.python_version()}, numpy {np.__version__}, scipy {scipy.__version__}, "
                  f"numba {numba.__version__}, forcekit {getattr(forcekit, '__version__', '?')}\n")


def load_now():
    """The 1-minute load average now (printed with every line: the machine is shared)."""
    return f"{os.getloadavg()[0]:.2f}"


def machine_line():
    """The machine and the load, printed under every table."""
    return (f"machine: {os.cpu_count()} cores ({len(os.sched_getaffinity(0))} usable), {cpu_name()}; "
            f"load average {', '.join(f'{x:.2f}' for x in os.getloadavg())} at the end of the table")


def interleaved(fns, rounds):
    """Median wall time (s) and last result of each of ``fns`` (name -> callable), called in
    turn round after round (the order rotating), so a burst of load meets every line alike."""
    names = list(fns)
    times, out = {n: [] for n in names}, {}
    for r in range(rounds):
        for n in names[r % len(names):] + names[:r % len(names)]:
            t0 = time.perf_counter()
            out[n] = fns[n]()
            times[n].append(time.perf_counter() - t0)
    return {n: (float(np.median(times[n])), out[n]) for n in names}


def new_table(title, columns):
    table = Table(title=title)
    for i, col in enumerate(columns):
        table.add_column(col, justify="left" if i == 0 else "right")
    return table


# --- data -------------------------------------------------------------------------------

def record(model, n_samples, seed):
    """Exact open-loop response of ``model`` to the thesis' PRBS (5 ms), plus output noise."""
    excitation = prbs(n_samples * TS_DATA, TS_DATA, amplitude=0.6, dominating_frequency=20.0,
                      seed=seed, name="PRBS +-0.6 Nm, f_d = 20 Hz")
    return open_loop_response(model, excitation, noise_std=NOISE_STD, seed=seed + 1)


def armax_sets(sizes=SIZES):
    """N -> 10 ms data of N samples: every second sample of the 5 ms record, detrended (App. B.1)."""
    z = record(PRESET, 2 * max(sizes), seed=0).decimate(2, antialias=False, offset=1)
    return {N: z.window(0, N).detrend("constant").detrend("linear") for N in sizes}


def pem_sets(sizes=SIZES):
    """N -> the first N samples (5 ms) of a record of the consistent joint."""
    d = record(JOINT, max(sizes), seed=10)
    return {N: d.window(0, N) for N in sizes}


def emps_sets():
    """(label, data, IDIM settings) of the EMPS record, shortened and decimated; None without it."""
    if not EMPS.is_file():
        return None
    d = IODataset.from_mat(EMPS, input="vir", input_scale="gtau", output="qm", time="t",
                           input_names=("force",), input_units=("N",), output_units=("m",))
    sets = [(f"first {k}/4", d.window(0, k * d.N // 4), {}) for k in (1, 2, 3)]
    sets.append(("full record", d, {}))
    for q in (2, 4):  # the same 100 Hz cut-off: bandwidth 20 Hz given, not fs / 50
        sets.append((f"decimated by {q}", d.decimate(q), {"bandwidth_hz": 20.0}))
    return d, sets


# --- baselines: ARMAX -------------------------------------------------------------------

def _armax_problem(data, orders=ARMAX_ORDERS):
    """y(t0:), the ARX regressor rows [-y(t-1..t-na), u(t-nk..t-nk-nb+1)] and t0."""
    na, nb, nc, nk = orders
    u, y = np.asarray(data.u, float).ravel(), np.asarray(data.y, float).ravel()
    t0 = max(na, nk + nb - 1, nc)
    N = y.size
    cols = [-y[t0 - k:N - k] for k in range(1, na + 1)] + \
           [u[t0 - k:N - k] for k in range(nk, nk + nb)]
    return y[t0:], np.column_stack(cols)


def armax_errors(theta, y0, Phi, n_ab):
    """Prediction errors e = (A y - B u) / C, the filter 1/C started at rest (same criterion)."""
    return signal.lfilter([1.0], np.concatenate([[1.0], theta[n_ab:]]), y0 - Phi @ theta[:n_ab])


def armax_jacobian(theta, y0, Phi, n_ab):
    """de/dtheta: [-Phi / C, -e(t-k) / C] (the gradient of the criterion by filtering)."""
    c = np.concatenate([[1.0], theta[n_ab:]])
    e = armax_errors(theta, y0, Phi, n_ab)
    ef = signal.lfilter([1.0], c, e)
    J = np.zeros((y0.size, theta.size))
    J[:, :n_ab] = -signal.lfilter([1.0], c, Phi, axis=0)
    for k in range(1, theta.size - n_ab + 1):
        J[k:, n_ab + k - 1] = -ef[:-k]
    return J


#: forcekit's ARMAX stops when the relative decrease of V = sum e^2 that a full Gauss-Newton
#: step predicts, g^T (J^T J)^-1 g / V, is below ``tol``. MINPACK's ftol test is the same
#: quantity (its predicted relative reduction of the sum of squares, the Gauss-Newton one
#: as the damping vanishes, together with the actual one): ftol = forcekit's tol, and the
#: x and gradient tests, which forcekit does not have, at 1e-15 (MINPACK needs them > eps).
ARMAX_FTOL = ARMAX(*ARMAX_ORDERS).tol
ARMAX_OFF = 1e-15


def armax_scipy(data, analytic=False, orders=ARMAX_ORDERS):
    """ARMAX by scipy.optimize.least_squares (MINPACK Levenberg-Marquardt) from the ARX start,
    at forcekit's stopping rule (``ARMAX_FTOL``).

    Returns (theta, V = sum e^2, number of residual evaluations).
    """
    na, nb, nc, _ = orders
    y0, Phi = _armax_problem(data, orders)
    theta_arx = np.linalg.lstsq(Phi, y0, rcond=None)[0]
    theta0 = np.concatenate([theta_arx, np.zeros(nc)])
    res = optimize.least_squares(armax_errors, theta0, jac=armax_jacobian if analytic else "2-point",
                                 args=(y0, Phi, na + nb), method="lm", x_scale="jac",
                                 ftol=ARMAX_FTOL, xtol=ARMAX_OFF, gtol=ARMAX_OFF)
    return res.x, 2 * res.cost, res.nfev


def armax_forcekit(data):
    return ARMAX(*ARMAX_ORDERS).fit(data)


# --- baselines: grey-box PEM ------------------------------------------------------------

def two_mass_ss(p):
    """(A, B) of the two-mass joint (4.3) from J1, J2, k, d, D1, D2; state [phi1, w1, phi2, w2]."""
    J1, J2, k, d, D1, D2 = p
    A = np.array([[0.0, 1.0, 0.0, 0.0],
                  [-k / J1, -(d + D1) / J1, k / J1, d / J1],
                  [0.0, 0.0, 0.0, 1.0],
                  [k / J2, d / J2, -k / J2, -(d + D2) / J2]])
    return A, np.array([[0.0], [1.0 / J1], [0.0], [0.0]])


_C_OUT, _D_OUT = np.array([[1.0, 0.0, 0.0, 0.0]]), np.zeros((1, 1))


def output_dlsim(p, u, Ts):
    """Motor angle: scipy.signal.cont2discrete (ZOH, scipy's expm) and dlsim (a loop over samples)."""
    A, B = two_mass_ss(p)
    Ad, Bd, Cd, Dd, _ = signal.cont2discrete((A, B, _C_OUT, _D_OUT), Ts, method="zoh")
    return signal.dlsim((Ad, Bd, Cd, Dd, Ts), u)[1][:, 0]


def output_lfilter(p, u, Ts):
    """Motor angle: cont2discrete, then lfilter on the transfer function (ss2tf)."""
    A, B = two_mass_ss(p)
    Ad, Bd, Cd, Dd, _ = signal.cont2discrete((A, B, _C_OUT, _D_OUT), Ts, method="zoh")
    num, den = signal.ss2tf(Ad, Bd, Cd, Dd)
    return signal.lfilter(num[0], den, u)


def pem_scipy(data, start, output):
    """Output-error PEM with scipy.optimize.least_squares (trf, 2-point Jacobian), in the same
    coordinates as forcekit (log J1, J2, k; d, D1, D2 scaled by their start and >= 0), the same
    start and tolerances; covariance sigma^2 (J^T J)^+ from the optimiser's last Jacobian.

    Returns (parameters, sum e^2, number of residual evaluations).
    """
    u, y, Ts = np.asarray(data.u, float).ravel(), np.asarray(data.y, float).ravel(), data.Ts
    p0 = np.array([getattr(start.physical(), n) for n in PHYSICAL])
    scale = np.abs(p0[3:])

    def to_p(z):
        return np.concatenate([np.exp(z[:3]), z[3:] * scale])

    def residuals(z):
        with np.errstate(all="ignore"):
            e = y - output(to_p(z), u, Ts)
        return e if np.all(np.isfinite(e)) else np.full(y.size, 1e150)

    z0 = np.concatenate([np.log(p0[:3]), p0[3:] / scale])
    lo = np.array([-np.inf] * 3 + [0.0] * 3)
    res = optimize.least_squares(residuals, z0, jac="2-point", bounds=(lo, np.inf), method="trf",
                                 x_scale=1.0, ftol=1e-10, xtol=1e-10, gtol=1e-10, max_nfev=300)
    e = res.fun
    sigma2 = float(e @ e) / (y.size - z0.size)
    np.linalg.pinv(res.jac.T @ res.jac) * sigma2         # the covariance, as forcekit reports one
    return to_p(res.x), float(e @ e), res.nfev


# --- baseline: IDIM-LS ------------------------------------------------------------------

def idim_scipy(data, cutoff_hz=100.0):
    """The same IDIM-LS estimate written directly in SciPy, as a capable user would: the position
    through a 4th-order zero-phase Butterworth at ``cutoff_hz``, central differences, the force
    and the 4 columns [qdd, qd, sign(qd), 1] decimated in ONE stacked ``scipy.signal.decimate``
    (by floor(fs / cutoff_hz), ends trimmed by 4 cut-off periods), ONE ``lstsq``.
    Only the estimate: none of forcekit's checks, condition numbers or covariance."""
    f, p, Ts = np.asarray(data.u, float).ravel(), np.asarray(data.y, float).ravel(), data.Ts
    q = int(np.floor(1.0 / (Ts * cutoff_hz)))
    b, a = signal.butter(4, cutoff_hz * 2 * Ts)
    pf = signal.filtfilt(b, a, p)
    v, acc = np.empty_like(pf), np.empty_like(pf)
    v[1:-1] = (pf[2:] - pf[:-2]) / (2 * Ts)
    acc[1:-1] = (pf[2:] - 2 * pf[1:-1] + pf[:-2]) / Ts**2
    v[0], v[-1], acc[0], acc[-1] = v[1], v[-2], acc[1], acc[-2]
    Z = signal.decimate(np.stack([acc, v, np.sign(v), np.ones_like(v), f]), q, ftype="iir",
                        zero_phase=True, axis=-1)
    trim = int(np.ceil(4.0 / (cutoff_hz * Ts * q)))
    Z = Z[:, trim:-trim]
    return np.linalg.lstsq(Z[:4].T, Z[4], rcond=None)[0]


# --- warm-up ----------------------------------------------------------------------------

_COLD_SNIPPET = """
import time; t0 = time.perf_counter()
import sys; sys.path.insert(0, {src!r}); sys.path.insert(0, {here!r})
import bench_identification as b
t1 = time.perf_counter()
za = b.armax_sets((1250,))[1250]; zp = b.pem_sets((1250,))[1250]
t2 = time.perf_counter(); b.armax_forcekit(za)
t3 = time.perf_counter(); b.TwoMassPEM().fit(zp)
t4 = time.perf_counter(); print(t1 - t0, t3 - t2, t4 - t3)
"""


def warm_up(cold, armax_data, pem_data, emps):
    """First fits in this process (numba kernels from the on-disk cache) and, optionally, in a
    fresh interpreter with an empty numba cache (imports, compile)."""
    rows = []
    n_a, n_p = min(armax_data), min(pem_data)
    t, _ = best_of(lambda: armax_forcekit(armax_data[n_a]), 1)
    rows.append((f"first ARMAX fit in this process ({n_a} samples)", t))
    t, _ = best_of(lambda: TwoMassPEM().fit(pem_data[n_p]), 1)
    rows.append((f"first TwoMassPEM fit in this process ({n_p} samples, disk cache)", t))
    if emps is not None:
        t, _ = best_of(lambda: RigidJointIDIM().fit(emps), 1)
        rows.append(("first RigidJointIDIM fit in this process (EMPS)", t))
    # the baselines' first calls (scipy's own lazy imports), not reported
    armax_scipy(armax_data[n_a])
    pem_scipy(pem_data[n_p], initial_model(pem_data[n_p]), output_lfilter)
    if emps is not None:
        idim_scipy(emps)
    if cold:
        imp, armax_first, pem_first = cold_run(_COLD_SNIPPET)
        rows += [("imports in a fresh interpreter (numpy, scipy, numba, forcekit, rich)", imp),
                 ("first ARMAX fit, fresh interpreter", armax_first),
                 ("compile + first TwoMassPEM fit, empty numba cache", pem_first)]
    table = new_table("Warm-up (not included in any timing below)", ["what", "time (s)"])
    for name, t in rows:
        table.add_row(name, f"{t:.3f}")
    console.print(table)


# --- 1. ARMAX ---------------------------------------------------------------------------

def bench_armax(sets):
    """ARMAX [4 2 2 1] against least_squares on the same criterion, N = 1250 .. 20000."""
    table = new_table(
        f"1. ARMAX {list(ARMAX_ORDERS)} at 10 ms: forcekit ARMAX.fit vs scipy least_squares "
        "('lm', ARX start) on the same prediction errors",
        ["N", "forcekit ms", "iters", "lm 2-point ms", "forcekit is", "nfev", "lm analytic ms",
         "forcekit is ", "nfev ", "max|dtheta|", "V_lm/V_fk - 1", "load"])
    t_fk, t_fd, t_an = [], [], []
    for N, data in sets.items():
        r = interleaved({"fk": lambda: armax_forcekit(data), "fd": lambda: armax_scipy(data),
                         "an": lambda: armax_scipy(data, analytic=True)}, 9 if N <= 5000 else 5)
        (tf, m), (td, (th_d, V_d, nf_d)), (ta, (th_a, V_a, nf_a)) = r["fk"], r["fd"], r["an"]
        y0, Phi = _armax_problem(data)
        V_fk = float(np.sum(armax_errors(m.params_, y0, Phi, ARMAX_ORDERS[0] + ARMAX_ORDERS[1]) ** 2))
        dth = max(np.max(np.abs(th_d - m.params_)), np.max(np.abs(th_a - m.params_)))
        dV = min(V_d, V_a) / V_fk - 1
        t_fk.append(tf), t_fd.append(td), t_an.append(ta)
        table.add_row(f"{N}", f"{1e3 * tf:.1f}", f"{m.n_iter_}", f"{1e3 * td:.1f}",
                      ratio_text(td, tf), f"{nf_d}", f"{1e3 * ta:.1f}", ratio_text(ta, tf),
                      f"{nf_a}", f"{dth:.1e}", f"{dV:+.1e}", load_now())
    sizes = list(sets)
    table.add_row("slope", f"{slope(sizes, t_fk):.2f}", "", f"{slope(sizes, t_fd):.2f}", "", "",
                  f"{slope(sizes, t_an):.2f}", "", "", "", "", "")
    console.print(table)
    console.print(machine_line())
    console.print(f"Times: medians of interleaved rounds (9 up to N = 5000, then 5). Both lm lines "
                  f"stop by forcekit's rule: ftol = {ARMAX_FTOL:g} (forcekit's ARMAX tol: the relative "
                  f"decrease of V a Gauss-Newton step predicts), xtol = gtol = {ARMAX_OFF:g} (off).")
    d = sets[ARMAX_HEADLINE]
    console.print(f"slope: exponent p of time ~ N^p fitted over N = {sizes[0]}..{sizes[-1]}. "
                  f"max|dtheta|: largest difference of [a1..a4, b1, b2, c1, c2] between a baseline and "
                  f"forcekit; V: sum of squared prediction errors at the optimum.")
    console.print(f"py peak MiB at N = {ARMAX_HEADLINE}: forcekit {python_peak(lambda: armax_forcekit(d)):.2f}, "
                  f"lm 2-point {python_peak(lambda: armax_scipy(d)):.2f}, "
                  f"lm analytic {python_peak(lambda: armax_scipy(d, analytic=True)):.2f}")
    i = sizes.index(ARMAX_HEADLINE)
    console.print(f"process peak RSS so far: {rss_mib():.0f} MiB\n")
    return t_fk[i]


def bench_thirdparty(sets, python=None):
    """ARMAX [4 2 2 1] at N = ARMAX_HEADLINE by SIPPY and SysIdentPy (_thirdparty_identification):
    in this process when they import here, else with ``python``, an interpreter of a separate
    environment that has them; skipped (with the reason) otherwise."""
    import json
    import subprocess
    import sys
    import tempfile

    import _thirdparty_identification as tp

    N = ARMAX_HEADLINE
    data = sets[N]
    u, y = np.asarray(data.u, float).ravel(), np.asarray(data.y, float).ravel()
    rounds = 3
    t_fk, m = interleaved({"fk": lambda: armax_forcekit(data)}, 9)["fk"]
    if tp.available():
        where, results = "this process", tp.run(u, y, rounds)
    elif python:
        with tempfile.TemporaryDirectory() as tmp:
            path = os.path.join(tmp, "armax.npz")
            np.savez(path, **{f"u{N}": u, f"y{N}": y})
            proc = subprocess.run([python, tp.__file__, path, str(N), str(rounds)],
                                  capture_output=True, text=True, timeout=600)
        if proc.returncode != 0:
            console.print(f"1b. third-party ARMAX: {python} failed: {proc.stderr.strip()[-300:]}\n")
            return
        where = f"a separate environment ({python})"
        results = json.loads(proc.stdout.strip().splitlines()[-1])   # the packages print warnings
        t_after, _ = interleaved({"fk": lambda: armax_forcekit(data)}, 9)["fk"]
        t_fk = 0.5 * (t_fk + t_after)
    else:
        console.print("1b. third-party ARMAX skipped: neither sippy_unipi nor sysidentpy imports here "
                      "(SysIdentPy 0.9 pins numpy <= 2.3.5); give --thirdparty-python with the "
                      "interpreter of an environment that has them.\n")
        return
    if not results:
        console.print(f"1b. third-party ARMAX skipped: no package imports in {where}.\n")
        return
    table = new_table(f"1b. ARMAX {list(ARMAX_ORDERS)}, N = {N}: third-party packages, run in {where}",
                      ["package", "estimator", "ms", "rounds", "forcekit ms", "forcekit is",
                       "max|d a,b|", "max|d c|", "V/V_fk - 1", "load"])
    y0, Phi = _armax_problem(data)
    n_ab = ARMAX_ORDERS[0] + ARMAX_ORDERS[1]
    V_fk = float(np.sum(armax_errors(m.params_, y0, Phi, n_ab) ** 2))
    for r in results:
        th = np.array([np.nan if x is None else x for x in r["theta"]])
        d_ab = np.max(np.abs(th[:n_ab] - m.params_[:n_ab]))
        has_c = bool(np.all(np.isfinite(th[n_ab:])))
        stable_c = has_c and bool(np.all(np.abs(np.roots(np.r_[1.0, th[n_ab:]])) < 1))
        V = float(np.sum(armax_errors(th, y0, Phi, n_ab) ** 2)) if stable_c else np.nan
        table.add_row(f"{r['package']} {r['version']}", r["estimator"], f"{1e3 * r['t']:.0f}",
                      f"{r['rounds']}", f"{1e3 * t_fk:.1f}", ratio_text(r["t"], t_fk),
                      f"{d_ab:.1e}",
                      f"{np.max(np.abs(th[n_ab:] - m.params_[n_ab:])):.1e}" if has_c else "-",
                      f"{V / V_fk - 1:+.1e}" if stable_c else ("unstable C" if has_c else "-"),
                      load_now())
    console.print(table)
    console.print(machine_line())
    numpy_tp = results[0].get("numpy", "?")
    console.print(f"Third-party times: medians of {rounds} calls (the OPT fit: 1) after a first call on "
                  f"500 samples, numpy {numpy_tp} there; forcekit: the median of 9 ARMAX fits in this "
                  "process" + (" before and 9 after (their mean)" if where != "this process" else "") +
                  ". A ratio across two processes, not interleaved. V: the criterion of table 1 "
                  "(forcekit's prediction errors) at the package's estimate.\n")


# --- 2. grey-box PEM --------------------------------------------------------------------

def bench_pem(sets, naive=False):
    """TwoMassPEM (output error, physical) against least_squares with scipy's sampling and
    lfilter (the fair baseline); with ``naive``, also dlsim (a Python loop over the samples)."""
    cols = ["N", "fk, own start ms", "fk ms", "nfev", "c2d+lfilter ms", "forcekit is", "nfev ",
            "max rel dp", "V_b/V_fk - 1"]
    if naive:
        cols[7:7] = ["extra: c2d+dlsim ms", "forcekit is ", "nfev  "]
    table = new_table(
        "2. Grey-box PEM at 5 ms (J1, J2, k, d, D1, D2, output error): forcekit TwoMassPEM.fit vs "
        "least_squares ('trf', 2-point) with cont2discrete + lfilter" +
        (" (and, extra, + dlsim)" if naive else ""), cols + ["load"])
    t_def, t_fk, t_dl, t_lf = [], [], [], []
    for N, data in sets.items():
        start = initial_model(data)                      # the same start for every line
        r = interleaved({"own": lambda: TwoMassPEM().fit(data),
                         "fk": lambda: TwoMassPEM(initial=start).fit(data),
                         "lf": lambda: pem_scipy(data, start, output_lfilter)},
                        9 if N <= 5000 else 5)
        (t0, _), (tf, m), (tl, (p_l, V_l, nf_l)) = r["own"], r["fk"], r["lf"]
        p_fk = np.array([m.params_[n] for n in PHYSICAL])
        V_fk = 2 * m.cost_
        rel, V_b = np.abs(p_l / p_fk - 1), V_l
        row = [f"{N}", f"{1e3 * t0:.1f}", f"{1e3 * tf:.1f}", f"{m.nfev_}", f"{1e3 * tl:.1f}",
               ratio_text(tl, tf), f"{nf_l}"]
        if naive:
            td, (p_d, V_d, nf_d) = best_of(lambda: pem_scipy(data, start, output_dlsim),
                                           3 if N <= 5000 else 1)
            rel, V_b = np.maximum(rel, np.abs(p_d / p_fk - 1)), min(V_b, V_d)
            row += [f"{1e3 * td:.0f}", ratio_text(td, tf), f"{nf_d}"]
            t_dl.append(td)
        t_def.append(t0), t_fk.append(tf), t_lf.append(tl)
        table.add_row(*row, f"{rel.max():.1e} ({PHYSICAL[int(np.argmax(rel))]})",
                      f"{V_b / V_fk - 1:+.1e}", load_now())
    sizes = list(sets)
    row = ["slope", f"{slope(sizes, t_def):.2f}", f"{slope(sizes, t_fk):.2f}", "",
           f"{slope(sizes, t_lf):.2f}", "", ""]
    if naive:
        row += [f"{slope(sizes, t_dl):.2f}", "", ""]
    table.add_row(*row, "", "", "")
    console.print(table)
    console.print(machine_line())
    d = sets[PEM_HEADLINE]
    start = initial_model(d)
    m = TwoMassPEM(initial=start).fit(d)
    console.print("fk, own start: TwoMassPEM().fit(data), start values read off the data "
                  "(initial_model: spectral estimate, resonances, (4.6)) included; the other lines all "
                  "start from that estimate, computed outside the timing. forcekit's fit also "
                  "computes a central-difference Jacobian and the structural null space for the "
                  "covariance; the baselines take sigma^2 (J^T J)^+ from the optimiser's last Jacobian.")
    console.print("Times: medians of interleaved rounds (9 up to N = 5000, then 5). max rel dp: largest "
                  "relative difference of a physical parameter between a baseline and forcekit (and "
                  "which); V: sum of squared output errors at the optimum. Every line runs "
                  "least_squares at tolerances 1e-10, forcekit's TwoMassPEM tol." +
                  (" The extra c2d+dlsim line (a Python loop over the samples, not a fair "
                   "baseline) is the best of 3 up to N = 5000, then of 1." if naive else ""))
    true = np.array([getattr(JOINT.physical(), n) for n in PHYSICAL])
    fitted = np.array([m.params_[n] for n in PHYSICAL])
    first = np.array([getattr(start.physical(), n) for n in PHYSICAL])
    console.print(f"N = {PEM_HEADLINE}: forcekit estimate vs the true joint, largest relative error "
                  f"{np.max(np.abs(fitted / true - 1)):.1e} (start {np.max(np.abs(first / true - 1)):.1e})")
    console.print(f"py peak MiB at N = {PEM_HEADLINE}: forcekit (own start) "
                  f"{python_peak(lambda: TwoMassPEM().fit(d)):.2f}, forcekit "
                  f"{python_peak(lambda: TwoMassPEM(initial=start).fit(d)):.2f}, c2d+lfilter "
                  f"{python_peak(lambda: pem_scipy(d, start, output_lfilter)):.2f}")
    console.print(f"process peak RSS so far: {rss_mib():.0f} MiB\n")
    bench_pem_evaluation(sets)
    return t_def[sizes.index(PEM_HEADLINE)]


def bench_pem_evaluation(sets):
    """The cost of one residual evaluation: the exactly sampled model's output for N samples."""
    table = new_table(
        "2b. One model output (one residual evaluation) of the true joint, N samples at 5 ms",
        ["N", "forcekit µs", "c2d+lfilter µs", "forcekit is", "max|dy| lfilter",
         "extra: c2d+dlsim µs", "forcekit is ", "max|dy| dlsim", "load"])
    theta = JOINT.theta
    p = np.array([getattr(JOINT.physical(), n) for n in PHYSICAL])
    t_fk, t_dl, t_lf = [], [], []
    for N, data in sets.items():
        u = np.asarray(data.u, float).ravel()
        r = interleaved({"fk": lambda: simulate_two_mass(theta, TS_DATA, u),
                         "lf": lambda: output_lfilter(p, u, TS_DATA)}, 51)
        (tf, y_fk), (tl, y_lf) = r["fk"], r["lf"]
        td, y_dl = interleaved({"dl": lambda: output_dlsim(p, u, TS_DATA)}, 5)["dl"]
        t_fk.append(tf), t_dl.append(td), t_lf.append(tl)
        table.add_row(f"{N}", f"{1e6 * tf:.0f}", f"{1e6 * tl:.0f}", ratio_text(tl, tf),
                      f"{np.max(np.abs(y_lf - y_fk)):.1e}", f"{1e6 * td:.0f}", ratio_text(td, tf),
                      f"{np.max(np.abs(y_dl - y_fk)):.1e}", load_now())
    sizes = list(sets)
    table.add_row("slope", f"{slope(sizes, t_fk):.2f}", f"{slope(sizes, t_lf):.2f}", "", "",
                  f"{slope(sizes, t_dl):.2f}", "", "", "")
    console.print(table)
    console.print(machine_line())
    console.print("forcekit: simulate_two_mass (compiled 5x5 matrix exponential, ss2tf, lfilter), what "
                  "TwoMassPEM evaluates per residual; c2d: scipy.signal.cont2discrete (scipy.linalg.expm); "
                  "+lfilter: ss2tf and lfilter, the fair baseline; extra +dlsim: scipy.signal.dlsim, a "
                  "Python loop over the samples, for scale only. Medians of 51 interleaved rounds (dlsim: "
                  "5). max|dy|: largest difference of the motor angle (rad) from forcekit's.\n")


# --- 3. IDIM-LS -------------------------------------------------------------------------

def bench_idim(emps):
    """RigidJointIDIM on EMPS (full, shortened, decimated) against the same estimate in SciPy."""
    full, sets = emps
    table = new_table(
        "3. IDIM-LS of the EMPS joint (symmetric Coulomb), 1 kHz: forcekit RigidJointIDIM.fit vs "
        "the same estimate written directly in SciPy (one stacked decimate, one lstsq)",
        ["record", "N", "fc / q", "rows", "forcekit ms", "obs. ms", "scipy direct ms",
         "forcekit is", "M", "Fv", "Fc", "offset", "direct vs fk", "load"])
    n_short, t_short, t_full, t_full_direct = [], [], None, None
    for label, data, settings in sets:
        make = lambda: RigidJointIDIM(**settings)  # noqa: E731
        r = interleaved({"fk": lambda: make().fit(data), "obs": lambda: make().observation(data),
                         "direct": lambda: idim_scipy(data)}, 31)
        (tf, m), (to, _), (tl, th) = r["fk"], r["obs"], r["direct"]
        p = m.params_
        fk = np.array([p[n] for n in m.param_names_])
        if np.array_equal(th, fk):
            same = "identical"
        else:
            rel = np.abs(th / fk - 1)
            same = f"{rel.max():.1e} ({m.param_names_[int(np.argmax(rel))]})"
        table.add_row(label, f"{data.N}", f"{m.cutoff_hz_:g} Hz / {m.decimate_}", f"{m.n_rows_}",
                      f"{1e3 * tf:.2f}", f"{1e3 * to:.2f}", f"{1e3 * tl:.2f}", ratio_text(tl, tf),
                      f"{p['M']:.2f}", f"{p['Fv']:.1f}", f"{p['Fc']:.2f}", f"{p['offset']:.2f}",
                      same, load_now())
        if not settings:
            n_short.append(data.N), t_short.append(tf)
            if data is full:
                t_full, t_full_direct = tf, tl
    table.add_row("slope (rows 1-4)", "", "", "", f"{slope(n_short, t_short):.2f}", "", "", "",
                  "", "", "", "", "", "")
    console.print(table)
    console.print(machine_line())
    console.print("Times: medians of 31 interleaved rounds. obs. ms: RigidJointIDIM.observation alone "
                  "(filtering, differences, one stacked decimation of the force and the 4 columns). "
                  "M, Fv, Fc, offset: forcekit's estimate (kg, N s/m, N, N). scipy direct: the same "
                  "estimate written directly in SciPy (idim_scipy: filtfilt, central differences, one "
                  "stacked decimate, one lstsq), without forcekit's input checks, condition numbers and "
                  "covariance; direct vs fk: 'identical' (bit for bit) or the largest relative difference. The "
                  "shortest usable record is about a quarter of the data (the first 3000 samples hold "
                  "no velocity reversal: rank-deficient). Decimated records keep the 100 Hz cut-off "
                  "(bandwidth_hz=20).")
    console.print(f"full record: forcekit / scipy direct = {t_full / t_full_direct:.2f} "
                  f"(target <= 1.2), load {load_now()}")
    global IDIM_RATIO
    IDIM_RATIO = t_full / t_full_direct
    console.print(f"py peak MiB, full record: forcekit {python_peak(lambda: RigidJointIDIM().fit(full)):.2f}, "
                  f"scipy direct {python_peak(lambda: idim_scipy(full)):.2f}")
    console.print(f"process peak RSS so far: {rss_mib():.0f} MiB\n")
    return t_full


IDIM_RATIO = None   # forcekit / scipy direct on the full EMPS record, set by bench_idim


def targets(t_armax, t_pem, t_idim):
    table = new_table("Targets (after import and warm-up)", ["quantity", "target", "measured", ""])
    rows = [(f"ARMAX {list(ARMAX_ORDERS)}, {ARMAX_HEADLINE:,} samples", 0.5, t_armax),
            (f"grey-box PEM, {PEM_HEADLINE:,} samples, own start", 2.0, t_pem),
            ("IDIM-LS, EMPS (24,841 samples)", 0.05, t_idim)]
    for name, target, t in rows:
        if t is None:
            table.add_row(name, f"< {target:g} s", "skipped", "")
        else:
            table.add_row(name, f"< {target:g} s", f"{t:.4f} s",
                          f"{target / t:.0f}x under" if t < target else "over")
    if IDIM_RATIO is not None:
        table.add_row("IDIM-LS, EMPS: forcekit / the same estimate in SciPy", "<= 1.2",
                      f"{IDIM_RATIO:.2f}", "met" if IDIM_RATIO <= 1.2 else "missed")
    console.print(table)
    console.print(machine_line())


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--skip-cold", action="store_true",
                    help="skip the imports and compile time in a fresh interpreter with an empty "
                         "numba cache (a subprocess of a few seconds)")
    ap.add_argument("--dlsim", action="store_true",
                    help="add the naive grey-box PEM line with scipy.signal.dlsim (a Python loop over "
                         "the samples; not a fair baseline, about a minute)")
    ap.add_argument("--thirdparty", action="store_true",
                    help="add SIPPY (sippy_unipi) and SysIdentPy on the ARMAX data when they import "
                         "here (about half a minute)")
    ap.add_argument("--thirdparty-python", metavar="PYTHON",
                    help="the interpreter of a separate environment with sippy_unipi and/or "
                         "sysidentpy, to run them there when they do not import here")
    args = ap.parse_args()
    header()
    armax_data, pem_data = armax_sets(), pem_sets()
    emps = emps_sets()
    if emps is None:
        console.print(f"{EMPS} not found: the IDIM-LS section is skipped.\n")
    warm_up(not args.skip_cold, armax_data, pem_data, None if emps is None else emps[0])
    t_armax = bench_armax(armax_data)
    if args.thirdparty or args.thirdparty_python:
        bench_thirdparty(armax_data, args.thirdparty_python)
    t_pem = bench_pem(pem_data, naive=args.dlsim)
    t_idim = bench_idim(emps) if emps is not None else None
    targets(t_armax, t_pem, t_idim)


if __name__ == "__main__":
    main()
