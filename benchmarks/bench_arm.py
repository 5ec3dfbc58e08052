"""Benchmark of the three-joint arm on MuJoCo under the runtime (measurements, not tests).

The case is the thesis' circle on the tilted whiteboard (``circle-hybrid-5deg``): the
three-joint irb2000-shaped arm at a 1 ms physics step, hybrid force/position control
with the joint observer at the study's Ts = 5 ms (``--Ts`` for another rate), 5 N along the
board's normal.  When the study is
registered its run spec is used as it is (``spec.controller``, ``spec.backend()``: the
very objects ``forcekit run circle-hybrid-5deg`` runs), otherwise the same case is built
from ``forcekit.multibody``.

1. **Simulated seconds per wall second** (target: at least 5x real time on 2 cores):
   ``run_loop(law, MujocoArm, clock="simulated")`` (supervisor, records; and with the
   flight log), and ``simulate_task`` where it exists.
2. **forcekit's per-step overhead against bare ``mujoco.mj_step``** on the same model,
   the same trajectory: the torques forcekit's run applied are replayed into a bare
   ``MjData`` of the same model (``data.ctrl``, then the period's physics steps in one
   ``mj_step(model, data, nstep)`` call; for information also one Python call a physics
   step), the fair floor of any loop over this arm.  Between the two: the backend alone
   (``MujocoArm.write`` + ``read`` of the same torques, no law) and a hand-written loop
   of the same law object over bare MuJoCo (read ``qpos`` and the sensor, build the
   measurement, ``law.step``, clip, ``mj_step`` with ``nstep``: no supervisor, no records).
3. **The law's step** alone on the measurements of the run (median and p99 of single
   steps), compiled and in Python (``compiled=False``), with the share of a period.
4. Where a cycle's time goes, part by part (floors).
5. **Each loop's time over bare ``mj_step``'s, side by side** for the two periods
   (the study's 5 ms and 2 ms by default), with the load average, and which loops come
   within 2x of bare ``mj_step``.  ``simulate_task`` runs three ways: the default (whole
   cycles in one compiled call), its Python loop over the cycles (the law's compiled step
   and the backend's compiled period, one call each a cycle: the path of a backend it
   cannot step in compiled code) and the law's Python step, the reference.

Fair comparison: one process, the same model, everything warmed up first (a full run
of each variant), then ``--rounds`` interleaved rounds (each round runs every variant
once, the order rotated every round), medians with [min-max]; ratios are of medians.
Printed: the machine (cores, CPU, versions), the load average (``os.getloadavg``) at
the start and the end, the peak Python allocations (tracemalloc) of one untimed
forcekit run and the process peak RSS.

Run:  PYTHONPATH=src python benchmarks/bench_arm.py [--seconds 4] [--rounds 7] [--Ts 0.005 0.002] [--profile]
"""

from __future__ import annotations

import argparse
import dataclasses
import cProfile
import datetime
import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import io
import platform
import pstats
import tempfile
import time
from pathlib import Path

import numpy as np
from rich.console import Console
from rich.table import Table

import forcekit
from forcekit.runtime import SafetyLimits, run_loop

from _harness import cpu_name, python_peak, rss_mib  # noqa: E402

console = Console(width=140, highlight=False, markup=False)
STUDY = "circle-hybrid-5deg"


# --- the case --------------------------------------------------------------------------
def case():
    """(label, law, make_backend, arm): the study's run when registered, else built here."""
    try:
        from forcekit.studies import load_scenario

        sc = load_scenario(STUDY)
        spec = next(s for s in sc.runs if hasattr(s, "backend"))
        law = spec.controller
        return f"{STUDY}, run {spec.label!r}", law, spec.backend, law.arm
    except Exception as exc:         # noqa: BLE001 - the study is not there: the same case built here
        reason = f"{type(exc).__name__}: {exc}"
    from forcekit.multibody import (Circle, HybridForcePosition, MujocoArm, Whiteboard,
                                    irb2000_arm)

    arm = irb2000_arm(board=Whiteboard(tilt_deg=5.0), physics_dt=0.001)
    board = arm.board
    d = np.asarray(board.push_direction)
    u = np.cross(d, (0.0, 0.0, 1.0))
    u /= np.linalg.norm(u)
    v = np.cross(u, d)
    kin = arm.kinematics()
    kin.update(np.asarray(arm.home))
    centre = np.asarray(kin.position, dtype=float)
    law = HybridForcePosition(arm, push_direction=d, force_reference_N=5.0,
                              trajectory=Circle(centre, 0.05, u, v, period_s=4.0))
    return f"built here ({reason})", law, (lambda: MujocoArm(arm)), arm


def _limits(law) -> SafetyLimits:
    return SafetyLimits(torque=tuple(law.arm.torque_limits), wrench_force=100.0)


# --- the variants ------------------------------------------------------------------------
class Variants:
    """Each variant runs the case once for ``seconds`` and returns its wall time (s)."""

    def __init__(self, law, make_backend, arm, seconds: float) -> None:
        import mujoco

        self.mj, self.law, self.make, self.arm, self.seconds = mujoco, law, make_backend, arm, seconds
        self.Ts = float(law.Ts)
        self.n = round(seconds / self.Ts)
        self.sub = round(self.Ts / arm.physics_dt)
        # one forcekit run: the torques it applied, the measurements its law saw, the start
        backend = make_backend()
        recorder = _Recorder(law)
        rep = run_loop(recorder, backend, duration=seconds, clock="simulated", limits=_limits(law))
        if not rep.completed:
            raise RuntimeError(f"the reference run stopped: {rep.fault}")
        self.report, self.backend0 = rep, backend
        self.torques = np.asarray(backend.torque, dtype=float)
        self.q0 = np.asarray(backend.q[0], dtype=float)
        self.measurements = recorder.measurements
        self.model = backend.model if hasattr(backend, "model") else arm.model
        self._joint_qpos = np.array([self.model.jnt_qposadr[self.mj.mj_name2id(
            self.model, self.mj.mjtObj.mjOBJ_JOINT, name)] for name in
            (arm.motor_joints or arm.joints)])
        self._actuators = np.array([self.mj.mj_name2id(self.model, self.mj.mjtObj.mjOBJ_ACTUATOR, a)
                                    for a in arm.actuators])
        self._sensor = _wrench_sensor_slice(self.mj, self.model, arm)
        self.limits = np.asarray(arm.torque_limits, dtype=float)

    def fresh_data(self):
        """A bare MjData of the model at the run's start (the backend's q0, at rest)."""
        data = self.mj.MjData(self.model)
        data.qpos[self._joint_qpos] = self.q0
        self.mj.mj_forward(self.model, data)
        return data

    def bare_mj_step(self, per_step: bool = False) -> float:
        """The floor: the torques replayed, a period's physics steps in one ``mj_step`` call
        (``nstep``); or with ``per_step`` one Python call a physics step."""
        mj, model, data, sub = self.mj, self.model, self.fresh_data(), self.sub
        ctrl, acts = data.ctrl, self._actuators
        t = time.perf_counter()
        if per_step:
            for tau in self.torques:
                ctrl[acts] = tau
                for _ in range(sub):
                    mj.mj_step(model, data)
        else:
            for tau in self.torques:
                ctrl[acts] = tau
                mj.mj_step(model, data, nstep=sub)
        return time.perf_counter() - t

    def backend_alone(self) -> float:
        backend = self.make()
        layout = backend.layout
        m = np.full(layout.size, np.nan)
        backend.start(self.Ts, self.n)
        backend.warm_up()
        t = time.perf_counter()
        backend.read(m)
        for tau in self.torques:
            backend.write(tau)
            backend.read(m)
        wall = time.perf_counter() - t
        backend.stop()
        return wall

    def hand_loop(self) -> float:
        """The same law object in a plain loop over bare MuJoCo: what a user writes by hand."""
        mj, model, data, sub, law = self.mj, self.model, self.fresh_data(), self.sub, self.law
        layout = law.layout
        n = law.n_joints
        m = np.full(layout.size, np.nan)
        m[1 + n:1 + 2 * n] = 0.0
        W = layout.wrench_slice
        qadr, acts, sensor, lim = self._joint_qpos, self._actuators, self._sensor, self.limits
        state = law.initial_state(data.qpos[qadr].copy(), np.zeros(n))
        t = time.perf_counter()
        for k in range(self.n):
            m[0] = k * self.Ts
            m[1:1 + n] = data.qpos[qadr]
            m[W] = data.sensordata[sensor]
            tau = np.clip(law.step(state, m), -lim, lim)
            data.ctrl[acts] = tau
            mj.mj_step(model, data, nstep=sub)
        return time.perf_counter() - t

    def forcekit(self, log: bool = False) -> float:
        backend = self.make()
        with tempfile.TemporaryDirectory() as tmp:
            path = Path(tmp) / "arm.fklog" if log else None
            t = time.perf_counter()
            rep = run_loop(self.law, backend, duration=self.seconds, clock="simulated",
                           limits=_limits(self.law), log=path)
            wall = time.perf_counter() - t
        if not rep.completed:
            raise RuntimeError(f"the run stopped: {rep.fault}")
        return wall

    def simulate_task(self, law=None, python_loop: bool = False) -> float:
        """``simulate_task`` (whole cycles in compiled code where it can), or with
        ``python_loop`` its loop over the cycles in Python (a backend of a MujocoArm subclass,
        which the compiled loop leaves to it): the law's compiled step, the backend's
        compiled period, one of each a cycle."""
        from forcekit.multibody import MujocoArm, simulate_task

        class PythonLoop(MujocoArm):
            pass

        backend = PythonLoop(self.arm, q0=self.q0) if python_loop else None
        t = time.perf_counter()
        simulate_task(self.arm, self.law if law is None else law, duration=self.seconds, q0=self.q0,
                      backend=backend)
        return time.perf_counter() - t

    @property
    def python_law(self):
        """The same law stepping in Python (``compiled=False``: the reference), or None."""
        if not hasattr(self, "_python_law"):
            fields = {f.name for f in dataclasses.fields(self.law)} if dataclasses.is_dataclass(self.law) else ()
            self._python_law = (dataclasses.replace(self.law, compiled=False) if "compiled" in fields
                                else None)
        return self._python_law

    def law_steps(self, law=None) -> np.ndarray:
        """Each step of the law timed alone, on the run's measurements, on a fresh state."""
        law = self.law if law is None else law
        n = law.n_joints
        state = law.initial_state(self.measurements[0][1:1 + n].copy(), np.zeros(n))
        out = np.empty(len(self.measurements))
        clock = time.perf_counter_ns
        for k, m in enumerate(self.measurements):
            t = clock()
            law.step(state, m)
            out[k] = clock() - t
        return out * 1e-9


class _Recorder:
    """The law, recording the measurements it is given (the run's, for the step timings)."""

    def __init__(self, law) -> None:
        self.law, self.measurements = law, []
        for name in ("Ts", "n_joints", "layout", "uses_true_state", "command_mode"):
            if hasattr(law, name):
                setattr(self, name, getattr(law, name))

    def initial_state(self, q0, r0=None):
        self.measurements.clear()        # the loop's warm-up steps come before the run's state
        return self.law.initial_state(q0, r0)

    def step(self, state, m):
        self.measurements.append(np.array(m))
        return self.law.step(state, m)


def _wrench_sensor_slice(mj, model, arm) -> np.ndarray:
    """The sensordata indices of the arm's force then torque sensor (those MujocoArm reads)."""
    from forcekit.multibody._mujoco_arm import FORCE_SENSOR, TORQUE_SENSOR   # the sensors' names

    out = []
    for name in (FORCE_SENSOR, TORQUE_SENSOR):
        adr = int(model.sensor_adr[mj.mj_name2id(model, mj.mjtObj.mjOBJ_SENSOR, name)])
        out.append(np.arange(adr, adr + 3))
    return np.concatenate(out)


def _best_us(fn, n: int = 1000, repeats: int = 7) -> float:
    """The best over ``repeats`` of the mean time of ``n`` calls (us): a floor, not a median."""
    for _ in range(100):
        fn()
    best = float("inf")
    for _ in range(repeats):
        t = time.perf_counter()
        for _ in range(n):
            fn()
        best = min(best, (time.perf_counter() - t) / n)
    return best * 1e6


def parts_table(v: Variants) -> None:
    """4. Where one cycle's time goes: each part timed alone (best of 7 x 1000 calls) on a
    measurement of the run in contact, mid-circle.  Reads some of the law's and the backend's
    private parts (a benchmark, not an API): a part that is not there is left out."""
    import mujoco as mj

    law = v.law
    m = v.measurements[len(v.measurements) * 3 // 4]
    t = float(m[0])
    n = law.n_joints
    state = law.initial_state(m[1:1 + n].copy(), np.zeros(n))
    q, w = m[1:1 + n].copy(), np.full(n, 0.1)
    raw = m[law.layout.wrench_slice].copy()
    rows = [("law.step(state, m), the whole step", lambda: law.step(state, m), "laws")]
    try:
        from forcekit.multibody import model_acceleration
        from forcekit.multibody._trajectory import acceleration_of

        model = law._model
        kin, wp, obs, traj = model.kin, model.wrench, law.observer, law.trajectory
        ws = state[law._wrench_offset:law._wrench_offset + int(wp.state_size)].copy()
        os_ = state[law._velocity_offset:law._velocity_offset + 3 * n].copy()
        rows += [
            ("  model copy: ArmKinematics.update(q, w) (the Python step's)", lambda: kin.update(q, w),
             "arm"),
            ("  WrenchProcessing.process", lambda: wp.process(ws, raw, kin.sensor_rotation), "wrench"),
            ("  trajectory position, velocity, acceleration",
             lambda: (traj.position(t), traj.velocity(t), acceleration_of(traj, t)), "laws"),
            ("  observer correct + model_acceleration + drive",
             lambda: (obs.correct(os_, q), obs.drive(os_, model_acceleration(
                 kin.mass_matrix, kin.bias, q, kin.jacobian, raw, model.damping, w))), "laws"),
            ("  np.all(np.isfinite(x)) x 4 (q, w, raw, f)",
             lambda: [np.all(np.isfinite(x)) for x in (q, w, raw, raw)], "laws"),
        ]
        fast = getattr(law, "_compiled_step", None)
        if fast is not None:
            from forcekit.multibody import _task_kernels as K

            wv = np.zeros(n)
            st2 = state.copy()
            p = fast._tunables(law._packed)      # the array type the kernels are compiled for
            m_fast = np.array(m)   # (a name of its own: the lambdas read it when called)
            rows += [
                ("  compiled step: velocity_step (observer)",
                 lambda: K.velocity_step(fast._icfg, fast._fcfg, st2, m_fast, wv), "laws"),
                ("  compiled step: the model copy's MuJoCo calls (evaluate_raw)",
                 lambda: kin.evaluate_raw(q, w, fast._gravity), "arm"),
                ("  compiled step: torque_step (wrench, trajectory, law, inertia, observer drive)",
                 lambda: K.torque_step(fast._icfg, fast._fcfg, p, st2, m_fast, wv, kin.site_xpos,
                                       kin.site_xmat, kin.raw, kin.results, fast._ref), "laws"),
            ]
    except (AttributeError, ImportError):
        pass
    backend = v.make()
    backend.start(v.Ts, 10 ** 6)
    mm = np.full(law.layout.size, np.nan)
    tau = np.asarray(v.torques[len(v.torques) * 3 // 4])
    rows.append(("MujocoArm.write + read (no contact: the start pose)",
                 lambda: (backend.write(tau), backend.read(mm)), "arm"))
    data, model_ = getattr(backend, "_data", None), getattr(backend, "_model", None)
    if data is not None:
        rows.append(("  mujoco.mj_step x 2 (one period)",
                     lambda: (mj.mj_step(model_, data), mj.mj_step(model_, data)), "mujoco"))
    if hasattr(backend, "_record"):
        rows.append(("  MujocoArm._record (the per-cycle records)", backend._record, "arm"))
    a3, b3 = np.array([1.0, 2.0, 3.0]), np.array([3.0, 2.0, 1.0])
    rows.append(("  np.cross of two 3-vectors (once per pen-board contact in _record)",
                 lambda: np.cross(a3, b3), "arm"))
    table = Table("part", "us (floor)", "share of a period", "in the files of",
                  title="4. where a cycle's time goes (each part alone, best of 7 x 1000 calls)")
    for name, fn, owner in rows:
        us = _best_us(fn)
        table.add_row(name, f"{us:.1f}", f"{us * 1e-6 / v.Ts:.1%}", owner)
    console.print(table)


# --- the tables --------------------------------------------------------------------------
def interleaved(fns: dict, rounds: int) -> dict[str, np.ndarray]:
    """Wall times of each variant over ``rounds`` rounds, the order rotated every round."""
    names = list(fns)
    times = {name: [] for name in names}
    for r in range(rounds):
        order = names[r % len(names):] + names[:r % len(names)]
        for name in order:
            times[name].append(fns[name]())
    return {name: np.asarray(t) for name, t in times.items()}


def header(label: str) -> tuple[float, ...]:
    import mujoco

    load = os.getloadavg()
    console.print(f"forcekit {forcekit.__version__} arm benchmark, "
                  f"{datetime.datetime.now().isoformat(timespec='seconds')}; case: {label}")
    console.print(f"{os.cpu_count()} cores, {cpu_name()}, {platform.machine()}; Python "
                  f"{platform.python_version()}, numpy {np.__version__}, mujoco {mujoco.__version__}, "
                  f"OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS')}; load average "
                  f"{load[0]:.2f} {load[1]:.2f} {load[2]:.2f} at the start (the target is for an idle "
                  "machine)")
    return load


BARE = "bare mujoco.mj_step, replayed torques"
BARE_PER_STEP = "  the same, one Python call a physics step"


def run_period(label: str, law, make, arm, args) -> tuple[dict[str, np.ndarray], Variants]:
    """Tables 1-4 at the law's period; returns the wall times of each variant."""
    t = time.perf_counter()
    v = Variants(law, make, arm, args.seconds)
    console.print(f"\n=== {label}\nwarm-up (the first forcekit run: model copies, observer, compiled "
                  f"steps from the cache): {time.perf_counter() - t:.2f} s; {v.n} controller periods of "
                  f"{v.Ts * 1e3:g} ms, {v.sub} physics steps of {arm.physics_dt * 1e3:g} ms each")
    fns = {BARE: v.bare_mj_step,
           BARE_PER_STEP: lambda: v.bare_mj_step(per_step=True),
           "MujocoArm write + read, replayed torques": v.backend_alone,
           "hand-written loop: law.step + mj_step": v.hand_loop,
           "forcekit run_loop(law, MujocoArm)": v.forcekit,
           "forcekit run_loop + flight log": lambda: v.forcekit(log=True)}
    try:
        from forcekit.multibody import simulate_task  # noqa: F401

        fns["forcekit simulate_task(arm, law)"] = v.simulate_task
        fns["simulate_task, its Python loop over the cycles"] = lambda: v.simulate_task(python_loop=True)
        if v.python_law is not None:
            fns["forcekit simulate_task, the law's Python step (compiled=False)"] = (
                lambda: v.simulate_task(v.python_law))
    except ImportError:
        pass
    for fn in fns.values():          # every variant once before anything is timed
        fn()
    times = interleaved(fns, args.rounds)
    bare = float(np.median(times[BARE]))
    physics_steps = v.n * v.sub
    table = Table("variant", "wall s median [min-max]", "sim s / wall s", "us per physics step",
                  "overhead us per physics step", "vs bare mj_step",
                  title=f"1-2. {args.seconds:g} s simulated, {args.rounds} interleaved rounds")
    for name, t in times.items():
        med = float(np.median(t))
        table.add_row(name, f"{med:.3f} [{t.min():.3f}-{t.max():.3f}]", f"{args.seconds / med:.1f}x",
                      f"{med / physics_steps * 1e6:.1f}", f"{(med - bare) / physics_steps * 1e6:.1f}",
                      f"{med / bare:.2f}x")
    console.print(table)
    fk = float(np.median(times["forcekit run_loop(law, MujocoArm)"]))
    console.print(f"Target: forcekit run_loop at least 5x real time: {args.seconds / fk:.1f}x "
                  f"({'met' if args.seconds / fk >= 5 else 'NOT met'}).")
    steps = v.law_steps()
    steps_table = Table("what", "median us", "p99 us", "share of a period", "share of forcekit's cycle",
                        title=f"3. the law's step alone ({steps.size} steps of the run, timed one by one)")
    cycle = fk / v.n
    steps_table.add_row(type(law).__name__ + ".step(state, m)", f"{np.median(steps) * 1e6:.1f}",
                        f"{np.percentile(steps, 99) * 1e6:.1f}", f"{np.median(steps) / v.Ts:.1%}",
                        f"{np.median(steps) / cycle:.0%}")
    if v.python_law is not None:
        py = v.law_steps(v.python_law)
        steps_table.add_row("  the same, Python step (compiled=False)", f"{np.median(py) * 1e6:.1f}",
                            f"{np.percentile(py, 99) * 1e6:.1f}", f"{np.median(py) / v.Ts:.1%}",
                            f"{np.median(py) / cycle:.0%}")
    steps_table.add_row("forcekit's whole cycle (run_loop / periods)", f"{cycle * 1e6:.1f}", "-",
                        f"{cycle / v.Ts:.1%}", "100%")
    console.print(steps_table)
    parts_table(v)
    return times, v


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seconds", type=float, default=4.0, help="simulated seconds per run")
    ap.add_argument("--rounds", type=int, default=7, help="interleaved rounds")
    ap.add_argument("--profile", action="store_true", help="print where a forcekit run's time goes")
    ap.add_argument("--Ts", type=float, nargs="*", default=None,
                    help="controller periods (s); default the study's (5 ms, the thesis' rate) and 2 ms")
    args = ap.parse_args()
    label, law0, make, arm = case()
    periods = [None, 0.002] if args.Ts is None else args.Ts
    load0 = header(label)
    summary = {}
    last = None
    for Ts in periods:                # the same law at another rate (a whole number of physics steps)
        law = law0 if Ts is None or Ts == law0.Ts else dataclasses.replace(law0, Ts=Ts)
        times, last = run_period(f"{label}, Ts = {law.Ts * 1e3:g} ms", law, make, arm, args)
        summary[law.Ts] = times
    load = os.getloadavg()
    table = Table("variant", *[f"Ts = {Ts * 1e3:g} ms: x bare mj_step [min-max]" for Ts in summary],
                  title="5. each loop's time over bare mj_step's, side by side (medians of the interleaved "
                        f"rounds; load average {load0[0]:.2f} at the start, {load[0]:.2f} at the end)")
    names = list(next(iter(summary.values())))
    for name in names:
        cells = []
        for times in summary.values():
            bare = times[BARE]
            r = float(np.median(times[name]) / np.median(bare))
            cells.append(f"{r:.2f}x [{times[name].min() / np.median(bare):.2f}-"
                         f"{times[name].max() / np.median(bare):.2f}]")
        table.add_row(name, *cells)
    console.print(table)
    for Ts, times in summary.items():
        bare = float(np.median(times[BARE]))
        within = [n for n in names if n != BARE and np.median(times[n]) <= 2.0 * bare]
        console.print(f"Ts = {Ts * 1e3:g} ms, within 2x of bare mj_step: "
                      f"{', '.join(within) if within else 'none'}.")
    peak = python_peak(last.forcekit)
    console.print(f"Peak Python allocations of one {args.seconds:g} s forcekit run (tracemalloc): "
                  f"{peak:.2f} MiB; process peak RSS {rss_mib():.0f} MiB; load average {load[0]:.2f} "
                  f"{load[1]:.2f} {load[2]:.2f} at the end.")
    if args.profile:
        prof = cProfile.Profile()
        prof.enable()
        last.simulate_task()
        prof.disable()
        out = io.StringIO()
        pstats.Stats(prof, stream=out).sort_stats("tottime").print_stats(20)
        console.print(out.getvalue())


if __name__ == "__main__":
    main()
