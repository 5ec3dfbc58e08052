"""Safe-gain maps: the desired stiffness and damping (K, D) certified against a range of walls.

A safe-gain map (``MapSpec("safe-gains", ...)``, run by
:func:`~forcekit.studies.run_map` like every map, on processes or Dask, with a
resumable store) asks at each grid point (K, D) of an impedance law:

* **certified robustly?**  :func:`forcekit.analysis.certify_robust` over the
  environment's box ``k in [kmin, kmax]``, ``c in [cmin, cmax]``: one
  piecewise-quadratic Lyapunov function of the normalised contact loop, verified
  at the box's corners and on a sample inside it.  Its status, its reason and
  its solve time are kept;
* **what does the implemented law do?**  The sampled-data law
  (:func:`~forcekit.simulation.simulate_batch`, the batched
  :func:`~forcekit.simulation.simulate`) from rest at ``x0`` against walls at
  the box's corners and its middle (k the geometric mean of kmin and kmax, c
  the mean of cmin and cmax), each run classified by the map metrics of
  :mod:`forcekit.studies._map_points` and reported as ``converged`` (settled),
  ``oscillating`` (still moving at the end of the run, or chattering on the
  surface) or ``diverged``; the point's outcome is the worst of its runs.

The laws (``controller``): ``'p'`` and ``'pi'``, impedance control (5.3)/(5.4)
with true velocity, whose loops are (5.8)/(5.9)
(:func:`~forcekit.analysis.impedance_contact_loop`, regulator gain ``Kc``,
integral time ``Ti``); ``'observer'``, observer-based impedance control (6.8) on
the joint (4.7): at each (K, D) the LQR feedback with weights diag(K, D, q3, q4)
and R (:func:`~forcekit.control.lqr_design`) and the observer with poles on a
Butterworth pattern of radius ``observer`` rad/s
(:func:`~forcekit.control.butterworth_observer`), its loop by
:func:`~forcekit.analysis.observer_contact_loop`.

As in every map, a certificate is a sufficient condition for the continuous
loop: a certified point whose simulation diverges is a finding (the 5 ms
sampling), an uncertified point that converges the certificate's conservatism.
The runs meet a measuring-only contact (the loop the certificates are about);
with contact damping the simulated surface lets go when the force reaches zero,
while the analysed damper acts as long as the arm penetrates.

Record fields besides those of every map (``key``, ``point``, ``seconds``):
``status``, ``certified`` (True / False / None for solver trouble or an error),
``reason``, ``verified``, ``solve_seconds`` (the certificate's own, when it
reports one), ``certificate_seconds`` (wall time of :func:`certify_robust`),
``simulated`` (the worst outcome), ``runs`` (per wall: ``k``, ``c``,
``simulated``, ``sim_status``, ``settling_time``, ``final_x3``, ``max_force``).

References
----------
Henriksson 2000, eqs. (5.3)-(5.4), (5.8)-(5.9) and the example of sec. 5.4
(Kc = 0.02, Ti = 2, K = 5, D = 1); eqs. (6.1)-(6.3), (6.8) and Appendix B.4 (the
LQR and Butterworth observer designs).  M. Johansson, *Piecewise linear control
systems*, PhD thesis, Lund 1999, Thm 4.1.  S. Boyd, L. El Ghaoui, E. Feron and
V. Balakrishnan, *Linear Matrix Inequalities in System and Control Theory*,
SIAM 1994, sec. 5.1 (LMIs affine in the data hold on the convex hull of the
vertices).
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from .._core.errors import ForcekitError, ParameterError

__all__ = ["SAFE_GAIN_CONTROLLERS", "SAFE_GAIN_OUTCOMES", "safe_gain_spec", "safe_gain_point",
           "safe_gain_counts", "safe_gain_figure", "check_safe_gain_fixed", "simulated_walls"]

#: the laws a safe-gain map is drawn for
SAFE_GAIN_CONTROLLERS = ("p", "pi", "observer")
#: the simulated outcomes, best first (a point's outcome is the worst of its runs)
SAFE_GAIN_OUTCOMES = ("converged", "oscillating", "diverged", "error")
#: the map metrics' outcome of one run -> the safe-gain outcome
_OUTCOME = {"settled": "converged", "not settled": "oscillating", "chattering": "oscillating",
            "diverged": "diverged"}
#: the fixed parameters that are whole numbers
_INTEGERS = ("refine", "verify_samples", "seed")
#: parameters of each law (the others are dropped from the fixed set, so they do not
#: change the store's fingerprint)
_LAW_PARAMETERS = {"p": ("Kc",), "pi": ("Kc", "Ti"), "observer": ("R", "q3", "q4", "observer")}


def check_safe_gain_fixed(fixed: dict[str, Any], axes: Mapping[str, Any]) -> None:
    """Validate (in place: drop the other laws' parameters) a safe-gain map's fixed parameters.

    Raises
    ------
    ParameterError
        Naming the value and what was expected.
    """
    law = fixed["controller"]
    if law not in SAFE_GAIN_CONTROLLERS:
        raise ParameterError(f"controller = {law!r}: expected one of {', '.join(SAFE_GAIN_CONTROLLERS)}")
    if fixed["method"] not in ("piecewise", "quadratic"):
        raise ParameterError(f"method = {fixed['method']!r}: expected 'piecewise' or 'quadratic'")
    for other in {n for names in _LAW_PARAMETERS.values() for n in names} - set(_LAW_PARAMETERS[law]):
        fixed.pop(other, None)
    kmin, kmax, cmin, cmax = (fixed[n] for n in ("kmin", "kmax", "cmin", "cmax"))
    if not (math.isfinite(kmin) and math.isfinite(kmax) and 0 < kmin <= kmax):
        raise ParameterError(f"k_range = ({kmin:g}, {kmax:g}): expected finite 0 < kmin <= kmax (N/rad)")
    if not (math.isfinite(cmin) and math.isfinite(cmax) and 0 <= cmin <= cmax):
        raise ParameterError(f"damping_range = ({cmin:g}, {cmax:g}): expected finite 0 <= cmin <= cmax "
                             "(N s/rad)")
    for name in _INTEGERS:
        value = fixed[name]
        if not (float(value).is_integer() and value >= 0):
            raise ParameterError(f"{name} = {value!r}: expected a whole number >= 0")
        fixed[name] = int(value)          # 2 and 2.0 are one map (the store's fingerprint)
    for name in _LAW_PARAMETERS[law]:
        if not fixed[name] > 0:
            raise ParameterError(f"{name} = {fixed[name]!r}: expected a number > 0")
    for name, positive in (("K", True), ("D", False)):
        values = np.atleast_1d(np.asarray(axes[name] if name in axes else fixed[name], float))
        if np.any(values <= 0) if positive else np.any(values < 0):
            raise ParameterError(f"{name} = {values.tolist()!r}: expected numbers {'> 0' if positive else '>= 0'}")


def safe_gain_spec(controller: str, k_range: Sequence[float], stiffness: Sequence[float],
                   damping: Sequence[float], *, damping_range: Sequence[float] = (0.0, 0.0),
                   model: Any = None, **fixed: Any):
    """The :class:`~forcekit.studies.MapSpec` of a safe-gain map over ``stiffness`` x ``damping``.

    Parameters
    ----------
    controller : {'p', 'pi', 'observer'}
        The law (see the module notes).
    k_range, damping_range : (float, float)
        The environment's contact stiffness (N/rad) and damping (N s/rad) ranges.
    stiffness, damping : sequence of float
        The grid of the desired stiffness K (N/rad) and damping D (N s/rad); for
        ``'observer'`` the LQR weights K and D of (6.1)-(6.2).
    model : TwoMassJoint, optional
        Default the thesis' eq. (4.7).
    **fixed
        Other parameters (defaults in ``MAP_KINDS['safe-gains']``): ``Kc``, ``Ti``,
        ``R``, ``q3``, ``q4``, ``observer``, ``xc``, ``xr``, ``method``,
        ``solver``, ``refine``, ``verify_samples``, ``seed``, ``duration``,
        ``Ts``, ``x0``.
    """
    from ._map_values import MapSpec

    try:
        kmin, kmax = (float(x) for x in k_range)
        cmin, cmax = (float(x) for x in damping_range)
    except (TypeError, ValueError):
        raise ParameterError(f"k_range = {k_range!r}, damping_range = {damping_range!r}: expected two numbers "
                  "each (low, high)") from None
    fixed = {"controller": controller, "kmin": kmin, "kmax": kmax, "cmin": cmin, "cmax": cmax, **fixed}
    return MapSpec("safe-gains", {"K": stiffness, "D": damping}, fixed, model=model)


# --- one point --------------------------------------------------------------------------

def _loop_and_law(model, p: Mapping[str, Any]):
    """(ContactLoop, the implemented controller) of the law at this point."""
    from .. import analysis
    from .. import control

    law, K, D = p["controller"], float(p["K"]), float(p["D"])
    if law in ("p", "pi"):
        Ti = float(p["Ti"]) if law == "pi" else None
        loop = analysis.impedance_contact_loop(model, controller=law, Kc=float(p["Kc"]), K=K, D=D,
                                               xc=float(p["xc"]), xr=float(p["xr"]), Ti=Ti)
        ctrl = control.ImpedanceController(K=K, D=D, Kc=float(p["Kc"]), Ti=math.inf if Ti is None else Ti,
                                           Ts=float(p["Ts"]), velocity="true")
        return loop, ctrl
    fb = control.lqr_design(model, K, D, float(p["R"]), float(p["q3"]), float(p["q4"]))
    obs = control.butterworth_observer(model, float(p["observer"]), Ts=float(p["Ts"]))
    loop = analysis.observer_contact_loop(model, fb, obs, xc=float(p["xc"]), xr=float(p["xr"]))
    return loop, control.ObserverImpedanceController(fb, obs)


def simulated_walls(p: Mapping[str, Any]) -> list[tuple[float, float]]:
    """The walls (k, c) a point is simulated against: the box's corners and its middle."""
    kmin, kmax, cmin, cmax = (float(p[n]) for n in ("kmin", "kmax", "cmin", "cmax"))
    corners = [(k, c) for k in (kmin, kmax) for c in (cmin, cmax)]
    middle = (math.sqrt(kmin * kmax), 0.5 * (cmin + cmax))
    walls = [corners[0], middle] + corners[1:]
    return sorted(dict.fromkeys(walls))


def _simulate_walls(model, p: Mapping[str, Any], controller) -> list[dict[str, Any]]:
    from ..models import ContactSpring
    from ..simulation import simulate_batch
    from ._map_points import _classify

    walls = simulated_walls(p)
    x0 = float(p["x0"])
    res = simulate_batch(model, controller, params={"k": [k for k, _ in walls], "damping": [c for _, c in walls]},
                         duration=float(p["duration"]), reference=float(p["xr"]),
                         contact=ContactSpring.measuring_only(k=walls[0][0]), surface=float(p["xc"]),
                         x0=[x0, 0.0, x0, 0.0], record=True)
    t = np.asarray(res.t)
    runs = []
    for i, (k, c) in enumerate(walls):
        out = _classify(np.asarray(res.signals["x"][i, :, 2]), t, int(res.status[i]))
        force = float(res.max_force[i])
        runs.append({"k": k, "c": c, "simulated": _OUTCOME[out["simulated"]],
                     "sim_status": out["sim_status"], "map_outcome": out["simulated"],
                     "settling_time": out["settling_time"], "final_x3": out["final_x3"],
                     "max_force": force if math.isfinite(force) else None})
    return runs


def _certified(cert) -> bool | None:
    """True only for a certificate whose status is 'certified' and that says it is certified."""
    status = str(cert.status).lower()
    if "trouble" in status or "error" in status:
        return None
    return bool(cert.certified) and status == "certified"


def _seconds(x) -> float | None:
    try:
        x = float(x)
    except (TypeError, ValueError):
        return None
    return x if math.isfinite(x) else None


def safe_gain_point(model, p: Mapping[str, Any]) -> dict[str, Any]:
    """The record of one (K, D) point (without ``key``, ``point`` and ``seconds``)."""
    from .. import analysis

    rec: dict[str, Any] = {}
    try:
        loop, ctrl = _loop_and_law(model, p)
    except ForcekitError as exc:
        return {"status": "error", "certified": None, "reason": str(exc), "simulated": "error",
                "runs": []}
    t0 = time.perf_counter()
    try:
        cert = analysis.certify_robust(
            loop, (float(p["kmin"]), float(p["kmax"])), (float(p["cmin"]), float(p["cmax"])),
            method=p["method"], solver=p["solver"], refine=int(p["refine"]),
            verify_samples=int(p["verify_samples"]), seed=int(p["seed"]))
        verification = getattr(cert, "verification", None)
        rec.update(status=str(cert.status), certified=_certified(cert),
                   reason=str(getattr(cert, "reason", "") or ""),
                   verified=(bool(getattr(verification, "passed", False)) if verification is not None
                             else None),
                   solve_seconds=_seconds(getattr(cert, "solve_seconds", None)))
    except ForcekitError as exc:
        rec.update(status="error", certified=None, reason=str(exc), verified=None, solve_seconds=None)
    rec["certificate_seconds"] = time.perf_counter() - t0
    try:
        runs = _simulate_walls(model, p, ctrl)
        rec["runs"] = runs
        rec["simulated"] = max((r["simulated"] for r in runs), key=SAFE_GAIN_OUTCOMES.index)
    except ForcekitError as exc:
        rec.update(runs=[], simulated="error", sim_message=str(exc))
    return rec


# --- the map's summary and figure -------------------------------------------------------------

def _certificate_label(certified) -> str:
    return {True: "certified", False: "not certified"}.get(certified, "trouble")


def safe_gain_counts(smap) -> dict[str, int]:
    """Points by (certificate, simulated outcome), and the certified points that diverge."""
    out: dict[str, int] = {}
    for r in smap.records:
        key = f"{_certificate_label(r.get('certified'))} / {r.get('simulated')}"
        out[key] = out.get(key, 0) + 1
    out["certified but diverged"] = sum(1 for r in smap.records
                                        if r.get("certified") is True and r.get("simulated") == "diverged")
    return out


def safe_gain_figure(smap, *, stem: str = "safe-gains", title: str | None = None,
                     design_point: tuple[float, float] | None = None):
    """The :class:`~forcekit.studies.FigureSpec` of a safe-gain map (drawn by the report).

    Its data: the K and D axes, the certificate (``certified``, ``not
    certified``, ``trouble``) and the simulated outcome on the grid (rows: D,
    columns: K), the environment's box, the law and, when given, a design point
    to mark.
    """
    from ._figure_specs import FigureSpec

    spec = smap.spec
    if spec.kind != "safe-gains":
        raise ParameterError(f"safe_gain_figure: a {spec.kind!r} map; expected a 'safe-gains' map")
    Ks, Ds = spec.axes["K"], spec.axes["D"]
    certificate = smap.field("certified").T           # (D, K): rows are D
    simulated = smap.field("simulated").T
    fixed = spec.fixed
    law = {"p": "P impedance control (5.8)", "pi": "PI impedance control (5.9)",
           "observer": "observer-based impedance control (6.8)"}[fixed["controller"]]
    box = f"k in [{fixed['kmin']:g}, {fixed['kmax']:g}] N/rad"
    if fixed["cmax"] > 0:
        box += f", c in [{fixed['cmin']:g}, {fixed['cmax']:g}] N s/rad"
    data = {"stiffness": list(Ks), "damping": list(Ds),
            "certificate": [[_certificate_label(c) for c in row] for row in certificate],
            "simulated": [[str(s) for s in row] for row in simulated],
            "controller": fixed["controller"], "environment": box,
            "title": title or f"Safe gains of {law} for {box}",
            "design_point": None if design_point is None else [float(x) for x in design_point],
            "weights": fixed["controller"] == "observer"}
    return FigureSpec(stem, "safe-gains", data)
