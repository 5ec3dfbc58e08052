"""One point of a stability map: its certificate and its simulated outcome.

Inside: :func:`evaluate_point` (the record of one grid point: for
``kind="pwq"`` the piecewise affine impedance loop and its Lyapunov
certificate, for ``kind="popov"`` the Popov criterion of (6.8); then one
sampled-data run from rest, classified as settled, not settled, diverged or
chattering; the run's contact is measuring-only, ``ContactSpring.measuring_only``,
because that is the loop both certificates are about, (5.8)-(5.9) and Fig 6.1) and :func:`evaluate_points` (a chunk of points, the unit of work an
executor runs).  The grid and the records are in
:mod:`forcekit.studies._map_values`; running the map in
:mod:`forcekit.studies._maps`.

References
----------
Henriksson 2000, sec. 5.4 and Appendix A (piecewise-quadratic certificate of
(5.8)/(5.9)), sec. 6.3 and Fig 6.2 (Popov); M. Johansson, *Piecewise linear
control systems*, PhD thesis, Lund 1999, Thm 4.1.
"""

from __future__ import annotations

import contextlib
import math
import time
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from .._core.errors import ForcekitError
from ._map_values import point_key

__all__ = ["evaluate_point", "evaluate_points"]

#: fraction of the run at its end over which "settled" is judged, and the tolerance
SETTLE_WINDOW, SETTLE_TOL, SETTLE_BAND = 0.2, 1e-2, 0.02


# --- one point ------------------------------------------------------------------------

def _classify(x3: np.ndarray, t: np.ndarray, status: int) -> dict[str, Any]:
    """'settled' if the arm position's spread over the last 20 % of the run is within 1 % of the
    transient's amplitude; the settling time is the last exit from a 2 % band."""
    names = {0: "ok", 1: "diverged", 2: "chattering"}
    out: dict[str, Any] = {"sim_status": names.get(int(status), str(status))}
    if status == 1:
        return {**out, "simulated": "diverged", "settling_time": None, "final_x3": None}
    if status == 2:
        return {**out, "simulated": "chattering", "settling_time": None, "final_x3": None}
    end = float(x3[-1])
    amplitude = max(float(np.max(np.abs(x3 - end))), 1e-12)
    tail = x3[t >= t[-1] * (1 - SETTLE_WINDOW)]
    spread = float(tail.max() - tail.min())
    outside = np.flatnonzero(np.abs(x3 - end) > SETTLE_BAND * amplitude)
    ts = float(t[outside[-1] + 1]) if outside.size and outside[-1] + 1 < t.size else (
        0.0 if not outside.size else float(t[-1]))
    settled = spread <= SETTLE_TOL * amplitude or amplitude <= 1e-9
    return {**out, "simulated": "settled" if settled else "not settled", "settling_time": ts,
            "final_x3": end, "tail_spread": spread}


def _simulate(model, params: Mapping[str, Any], controller) -> dict[str, Any]:
    return _simulate_rows(model, params, [controller])[0]


def _simulate_rows(model, params: Mapping[str, Any], controllers: Sequence) -> list[dict[str, Any]]:
    """The runs of :func:`_simulate` for several controllers of one type in one batch (one per row).

    Every row is computed as it would be alone (the batch kernel's rows are
    independent), so the records are those of one run per point.
    """
    from ..models import ContactSpring
    from ..simulation import simulate_batch

    x0 = float(params["x0"])
    k = float(params["k"])
    res = simulate_batch(model, controllers[0] if len(controllers) == 1 else list(controllers),
                         params={"k": [k] * len(controllers)},
                         duration=float(params["duration"]), reference=float(params["xr"]),
                         contact=ContactSpring.measuring_only(k=k),  # the model the certificate analyses, (5.8)-(5.9)
                         surface=float(params["xc"]), x0=[x0, 0.0, x0, 0.0], record=True)
    t = np.asarray(res.t)
    out = []
    for i in range(len(controllers)):
        x3 = np.asarray(res.signals["x"][i, :, 2])
        rec = _classify(x3, t, int(res.status[i]))
        rec["max_force"] = float(res.max_force[i]) if math.isfinite(res.max_force[i]) else None
        out.append(rec)
    return out


def _pwq_certificate(model, p: Mapping[str, Any]) -> dict[str, Any]:
    from ..analysis import certify, impedance_pwa

    rec: dict[str, Any] = {}
    Ti = float(p["Ti"]) if p["controller"] == "pi" else None
    try:
        system = impedance_pwa(model, controller=p["controller"], Kc=float(p["Kc"]), K=float(p["K"]),
                               D=float(p["D"]), k=float(p["k"]), xc=float(p["xc"]), xr=float(p["xr"]),
                               Ti=Ti)
        cert = certify(system, method=p["method"], solver=p["solver"])
        verified = bool(getattr(cert.verification, "passed", False))
        rec.update(status=str(cert.status), certified=is_certified(cert), verified=verified,
                   margin=_float_or_none(getattr(cert, "margin", None)),
                   solve_seconds=_float_or_none(getattr(cert, "solve_seconds", None)))
    except ForcekitError as exc:
        rec.update(status="error", certified=None, message=str(exc))
    return rec


def _pwq_controller(p: Mapping[str, Any]):
    from ..control import ImpedanceController

    Ti = float(p["Ti"]) if p["controller"] == "pi" else None
    return ImpedanceController(K=float(p["K"]), D=float(p["D"]), Kc=float(p["Kc"]),
                               Ti=Ti if Ti is not None else math.inf, Ts=float(p["Ts"]),
                               velocity="true")


def _x_inf(p: Mapping[str, Any]) -> float:
    from ..analysis import contact_equilibrium

    return contact_equilibrium(*(float(p[n]) for n in ("K", "k", "xc", "xr")))


def _pwq_point(model, p: Mapping[str, Any]) -> dict[str, Any]:
    rec = _pwq_certificate(model, p)
    try:
        rec.update(_simulate(model, p, _pwq_controller(p)))
    except ForcekitError as exc:
        rec.update(simulated="error", sim_message=str(exc))
    rec["x_inf"] = _x_inf(p)
    return rec


#: The parameters a chunk's pwq points may differ in and still share one simulation batch
#: (the controller's gains; the plant, contact, surface, run and sampling period are shared).
_BATCHED = frozenset({"K", "D", "Kc", "Ti"})


def _pwq_chunk(model, fixed: Mapping[str, Any], points: Sequence[Mapping[str, float]]) -> list[dict[str, Any]]:
    """The records of :func:`evaluate_point` for a chunk of pwq points, simulated in batches.

    Certificates are computed point by point; the runs of points that differ
    only in the controller's gains go to one :func:`simulate_batch` call (one
    plan for the plant and the run instead of one per point).  A batch that
    fails is run again point by point, so each point keeps its own message.
    Each record's ``seconds`` is its certificate's time plus its share of the batch.
    """
    recs, params, groups = [], [], {}
    for pt in points:
        t0 = time.perf_counter()
        p = {**fixed, **pt}
        rec = _pwq_certificate(model, p)
        try:
            ctrl = _pwq_controller(p)
        except ForcekitError as exc:
            ctrl = None
            rec["sim_error"] = str(exc)
        recs.append((rec, ctrl, time.perf_counter() - t0))
        params.append(p)
        if ctrl is not None:
            shared = tuple(sorted((k, repr(v)) for k, v in p.items() if k not in _BATCHED))
            groups.setdefault(shared, []).append(len(recs) - 1)
    sims: dict[int, tuple[dict, float]] = {}
    for members in groups.values():
        t0 = time.perf_counter()
        try:
            rows = _simulate_rows(model, params[members[0]], [recs[i][1] for i in members])
        except ForcekitError:
            rows = None
        share = (time.perf_counter() - t0) / len(members)
        for j, i in enumerate(members):
            if rows is not None:
                sims[i] = (rows[j], share)
                continue
            t1 = time.perf_counter()
            try:
                sim = _simulate(model, params[i], recs[i][1])
            except ForcekitError as exc:
                sim = {"simulated": "error", "sim_message": str(exc)}
            sims[i] = (sim, share + time.perf_counter() - t1)
    out = []
    for i, (pt, (rec, ctrl, seconds)) in enumerate(zip(points, recs)):
        if ctrl is None:
            sim, extra = {"simulated": "error", "sim_message": rec.pop("sim_error")}, 0.0
        else:
            sim, extra = sims[i]
        rec.update(sim)
        rec["x_inf"] = _x_inf(params[i])
        rec["seconds"] = seconds + extra
        out.append({"key": point_key(pt), "point": dict(pt), **rec})
    return out


def _popov_point(model, p: Mapping[str, Any]) -> dict[str, Any]:
    from ..control import ObserverImpedanceController, butterworth_observer, lqr_design
    from ..analysis import impedance_popov

    rec: dict[str, Any] = {}
    try:
        fb = lqr_design(model, float(p["K"]), float(p["D"]), float(p["R"]), float(p["q3"]), float(p["q4"]))
        res = impedance_popov(model, fb.K, fb.D, k=float(p["k"]), method=p["method"], solver=p["solver"],
                              feedback=fb)
        a = res.analysis
        rec.update(status=a.status, certified=res.certified if a.status != "numerical trouble" else None,
                   kmax=_float_or_none(res.kmax), slope=res.slope, c=res.c,
                   circle_kmax=_float_or_none(res.circle_kmax), margin=_float_or_none(res.margin),
                   multiplier=_float_or_none(res.multiplier),
                   solve_seconds=a.sweep.solve_seconds + (a.lmi.solve_seconds if a.lmi else 0.0))
    except ForcekitError as exc:
        return {"status": "error", "certified": None, "message": str(exc), "simulated": "error"}
    try:
        obs = butterworth_observer(model, float(p["observer"]), Ts=float(p["Ts"]))
        rec.update(_simulate(model, p, ObserverImpedanceController(fb, obs)))
    except ForcekitError as exc:
        rec.update(simulated="error", sim_message=str(exc))
    return rec


def _float_or_none(x) -> float | None:
    if x is None:
        return None
    x = float(x)
    return x if math.isfinite(x) else None


def is_certified(cert) -> bool | None:
    """True/False for a solved certificate problem; None for solver trouble (no result)."""
    status = str(cert.status).lower()
    if "trouble" in status or "error" in status:
        return None
    verification = getattr(cert, "verification", None)
    return bool(getattr(cert, "certified", status == "certified")
                and verification is not None and getattr(verification, "passed", False))


def evaluate_point(kind: str, fixed: Mapping[str, Any], point: Mapping[str, float], model=None) -> dict[str, Any]:
    """Certificate and simulated outcome at one grid point: the map's record (without ``key``)."""
    if model is None:
        from ..models import irb2000_joint1

        model = irb2000_joint1()
    t0 = time.perf_counter()
    p = {**fixed, **point}
    if kind == "safe-gains":
        from ._safe_gains import safe_gain_point

        rec = safe_gain_point(model, p)
    else:
        rec = _pwq_point(model, p) if kind == "pwq" else _popov_point(model, p)
    rec["seconds"] = time.perf_counter() - t0
    return {"point": dict(point), **rec}


def evaluate_points(kind: str, fixed: Mapping[str, Any], points: Sequence[Mapping[str, float]],
                    model=None) -> list[dict[str, Any]]:
    """:func:`evaluate_point` for a chunk of points (the unit of work sent to an executor).

    The simulations of a pwq chunk run in batches (:func:`_pwq_chunk`): the same
    records, computed with one plan per batch.

    The single-row simulations run with one numba thread (numba's thread count is
    per calling thread, so this does not change the worker's other tasks).
    """
    with _one_numba_thread():
        if kind == "pwq" and len(points) > 1:
            if model is None:
                from ..models import irb2000_joint1

                model = irb2000_joint1()
            return _pwq_chunk(model, fixed, points)
        return [{"key": point_key(pt), **evaluate_point(kind, fixed, pt, model)} for pt in points]


@contextlib.contextmanager
def _one_numba_thread():
    try:
        import numba
    except ImportError:  # pragma: no cover - numba is a dependency
        yield
        return
    before = numba.get_num_threads()
    numba.set_num_threads(1)
    try:
        yield
    finally:
        numba.set_num_threads(before)
