"""``forcekit certify`` and ``forcekit map``: stability certificates and maps."""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path
from typing import Annotated, Any, Optional

import typer
from rich.markup import escape
from rich.table import Table

from .._core.errors import ParameterError

from ._base import (OverwriteOption, _console, _errors_exit_2, _fmt, _plain, app, flags_named,
                    output_file_option, renamed_flags)
from ._design import (WEIGHT_RENAMES, _OBSERVER_SYNTAX, _WeightD, _WeightK, _WeightQ3, _WeightQ4,
                      _WeightR, _finite, _pairs, parse_observer)
from ._safe_gains import with_safe_gains


# --- certify: stability certificates (sec. 5.4, Appendix A; sec. 6.2-6.3) -------------------

certify_app = typer.Typer(
    help="Certify stability: piecewise-quadratic Lyapunov functions for the chapter-5 impedance "
         "loop (5.8)/(5.9) or your own piecewise affine system, the Popov criterion for the "
         "contact loop of (6.8), and the separation certificate (6.4)-(6.7). Exit status 0: "
         "certified, 1: not certified (or the solver failed: status \"numerical trouble\"), "
         "2: bad input.",
    no_args_is_help=True,
)
app.add_typer(certify_app, name="certify")

_ModelOption = Annotated[Optional[Path], typer.Option(
    "--model", metavar="FILE", help="A TOML model file (forcekit.models.save_model); default the "
                                    "thesis' eq. (4.7).")]
_JsonOption = Annotated[bool, typer.Option("--json", help="Print one JSON object on stdout.")]
_SolverOption = Annotated[str, typer.Option(
    "--solver", metavar="NAME", help="CVXPY solver of the LMIs (CLARABEL, SCS, ...).")]
# the environment's contact stiffness k (N/rad), the same flag in every command
_WALL_HELP = "Contact (wall) stiffness k of the environment (N/rad)"
#: chapter 5's desired stiffness and damping, and the wall, before one vocabulary
IMPEDANCE_RENAMES = {"--K": "--stiffness", "--D": "--damping", "--k": "--wall-stiffness"}
# the library's parameter names -> the flags (errors name what the user typed)
_LOOP_FLAGS = {"Kc": "--Kc", "Ti": "--Ti", "K": "--stiffness", "D": "--damping", "k": "--wall-stiffness",
               "xc": "--xc", "xr": "--xr"}
_WEIGHT_FLAGS = {"K": "--weight-K", "D": "--weight-D", "R": "--weight-R", "q3": "--weight-q3",
                 "q4": "--weight-q4", "k": "--wall-stiffness", "Ts": "--Ts"}


def _model(path: Path | None):
    from ..models import irb2000_joint1, load_model

    return load_model(path) if path is not None else irb2000_joint1()


def _listed(a) -> Any:
    import numpy as np

    if a is None:
        return None
    arr = np.asarray(a, dtype=float)
    return [[_finite(x) for x in row] for row in arr] if arr.ndim == 2 else [_finite(x) for x in arr.ravel()]


def pwq_document(cert) -> dict[str, Any]:
    """What ``forcekit certify pwq --json`` prints for a certificate."""
    verification = getattr(cert, "verification", None)
    if verification is not None and hasattr(verification, "to_dict"):
        verified = verification.to_dict()
    else:
        verified = _plain(verification)
    doc = {
        "status": str(cert.status),
        "method": str(cert.method),
        "cells": [{"label": getattr(c, "label", None), "A": _listed(c.A), "a": _listed(c.a)}
                  for c in cert.system.cells],
        "verified": verified,
        "solve_seconds": _finite(getattr(cert, "solve_seconds", float("nan"))),
    }
    for name in ("reason", "sliding", "refinements", "margin", "decay_rate", "solver"):
        if hasattr(cert, name):
            doc[name] = _plain(getattr(cert, name))
    if getattr(cert, "P", None) is not None:
        doc["P"] = [_listed(p) for p in cert.P]
    return doc


def _pwq_certified(cert) -> bool:
    from ..studies import is_certified

    return bool(is_certified(cert))


@certify_app.command("pwq", cls=renamed_flags(IMPEDANCE_RENAMES))
def certify_pwq_command(
    controller: Annotated[Optional[str], typer.Option(
        "--controller", metavar="{p,pi}", help="P control (5.3)/(5.8) or PI control (5.4)/(5.9).")] = None,
    Kc: Annotated[Optional[float], typer.Option("--Kc", help="Regulator gain (Nm/N).")] = None,
    Ti: Annotated[Optional[float], typer.Option("--Ti", help="Integral time (s), PI only.")] = None,
    K: Annotated[Optional[float], typer.Option(
        "--stiffness", help="Desired stiffness K of the impedance law (N/rad), eq. (5.2).")] = None,
    D: Annotated[Optional[float], typer.Option(
        "--damping", help="Desired damping D of the impedance law (N s/rad), eq. (5.2).")] = None,
    k: Annotated[Optional[float], typer.Option("--wall-stiffness", help=f"{_WALL_HELP}.")] = None,
    xc: Annotated[Optional[float], typer.Option("--xc", help="Surface position (rad).")] = None,
    xr: Annotated[Optional[float], typer.Option("--xr", help="Position reference (rad).")] = None,
    system: Annotated[Optional[Path], typer.Option(
        "--system", metavar="SYSTEM.toml",
        help="Your own piecewise affine system (format in the README) instead of the impedance loop.")] = None,
    method: Annotated[str, typer.Option(
        "--method", metavar="{quadratic,piecewise,polynomial}",
        help="One common quadratic Lyapunov function, or a piecewise quadratic one "
             "(Johansson 1999, Thm 4.1); with --k-range also 'polynomial': a piecewise polynomial one "
             "found by sum of squares (Prajna and Papachristodoulou 2003).")] = "piecewise",
    solver: _SolverOption = "CLARABEL",
    refine: Annotated[int, typer.Option("--refine", help="Cell refinements tried when the LMIs fail.")] = 2,
    decay_rate: Annotated[float, typer.Option(
        "--decay-rate", metavar="ALPHA",
        help="Require dV/dt <= -ALPHA V (1/s): V decays at least like exp(-ALPHA t).")] = 0.0,
    max_rate: Annotated[bool, typer.Option(
        "--max-decay-rate", help="Search for the largest ALPHA the LMIs certify (bisection).")] = False,
    k_range: Annotated[Optional[tuple[float, float]], typer.Option(
        "--k-range", metavar="KMIN KMAX",
        help="Certify every contact stiffness in [KMIN, KMAX] (N/rad) with one Lyapunov function "
             "(instead of --wall-stiffness).")] = None,
    damping_range: Annotated[Optional[tuple[float, float]], typer.Option(
        "--damping-range", metavar="CMIN CMAX",
        help="With --k-range: contact damping in [CMIN, CMAX] (N s/rad); default 0 0.")] = None,
    max_k: Annotated[bool, typer.Option(
        "--max-k", help="With --k-range: bisect for the largest certified KMAX from KMIN "
                        "(KMAX: the largest to try).")] = False,
    max_pieces: Annotated[int, typer.Option(
        "--max-pieces", metavar="N",
        help="With --k-range: cover the range by up to N pieces, one Lyapunov function each "
             "(proves every constant stiffness in it; default 1: one function).")] = 1,
    degree: Annotated[Optional[int], typer.Option(
        "--degree", metavar="D",
        help="With --method polynomial: the even degree of V (2, 4 or 6; default 4).")] = None,
    model: _ModelOption = None,
    as_json: _JsonOption = False,
) -> None:
    """A Lyapunov certificate of the impedance loop (5.8)/(5.9) or of SYSTEM.toml."""
    from ..analysis import check_solver

    with _errors_exit_2(), flags_named(_LOOP_FLAGS):
        if method == "polynomial" and k_range is None:
            raise ParameterError("--method = 'polynomial' without --k-range: the polynomial search "
                                 "certifies a range of contacts (give --k-range K K for one stiffness)")
        if degree is not None and method != "polynomial":
            raise ParameterError(f"--degree = {degree} with --method = {method!r}: the degree is that "
                                 "of a polynomial V (give --method polynomial)")
    if k_range is not None or damping_range is not None or max_k or max_pieces != 1:
        _certify_pwq_robust(controller=controller, Kc=Kc, Ti=Ti, K=K, D=D, k=k, xc=xc, xr=xr,
                            system=system, method=method, solver=solver, refine=refine,
                            decay_rate=decay_rate, max_rate=max_rate, k_range=k_range,
                            damping_range=damping_range, max_k=max_k, max_pieces=max_pieces,
                            model=model, as_json=as_json, degree=4 if degree is None else degree)
    with _errors_exit_2(), flags_named(_LOOP_FLAGS):
        if method not in ("quadratic", "piecewise"):
            raise ParameterError(f"--method = {method!r}: expected quadratic or piecewise")
        solver = check_solver(solver)
        if refine < 0:
            raise ParameterError(f"--refine = {refine}: expected an integer >= 0")
        if max_rate and decay_rate != 0:
            raise ParameterError(f"--decay-rate = {decay_rate} and --max-decay-rate: give one of them")
        from .. import analysis

        loop = {"--controller": controller, "--Kc": Kc, "--Ti": Ti, "--stiffness": K, "--damping": D,
                "--wall-stiffness": k, "--xc": xc, "--xr": xr}
        if system is not None:
            given = [name for name, value in loop.items() if value is not None]
            if given:
                raise ParameterError(f"--system and {', '.join(given)}: give either a system file or "
                                     "the impedance loop's parameters, not both")
            pwa = analysis.load_pwa_system(system)
        else:
            if controller not in ("p", "pi"):
                raise ParameterError(f"--controller = {controller!r}: expected p or pi (or give --system)")
            missing = [name for name in ("--Kc", "--stiffness", "--damping", "--wall-stiffness", "--xc", "--xr")
                       if loop[name] is None]
            if controller == "pi" and Ti is None:
                missing.append("--Ti")
            if missing:
                raise ParameterError(f"missing {', '.join(missing)} for --controller {controller}")
            if controller == "p" and Ti is not None:
                raise ParameterError(f"--Ti = {Ti}: P control has no integral time (use --controller pi)")
            pwa = analysis.impedance_pwa(_model(model), controller=controller, Kc=Kc, K=K, D=D, k=k,
                                         xc=xc, xr=xr, Ti=Ti)
        if max_rate:
            search = analysis.max_decay_rate(pwa, method, solver=solver, refine=refine)
            cert = search.certificate
            doc = pwq_document(cert)
            doc["decay_rate_search"] = {"alpha": _finite(search.alpha),
                                        "alpha_failed": _finite(search.alpha_failed),
                                        "solves": search.solves}
        else:
            cert = analysis.certify(pwa, method=method, solver=solver, refine=refine,
                                    decay_rate=decay_rate)
            doc = pwq_document(cert)
    ok = _pwq_certified(cert)
    if as_json:
        typer.echo(json.dumps(doc, allow_nan=False))
    else:
        _print_pwq(doc)
    raise typer.Exit(code=0 if ok else 1)


_ROBUST_FLAGS = {**_LOOP_FLAGS, "k_range": "--k-range", "k_min": "--k-range", "k_upper": "--k-range",
                 "damping_range": "--damping-range", "max_pieces": "--max-pieces", "degree": "--degree"}


def robust_document(cert, loop, search=None) -> dict[str, Any]:
    """``forcekit certify pwq --k-range ... --json``: the pwq document plus the box."""
    shown = cert
    if not cert.systems and cert.pieces:
        shown = cert.pieces[-1]
    if shown.systems:
        doc = pwq_document(shown.corner(-1))
    else:
        system = loop.normalized(*cert.vertices[-1])
        doc = {"status": None, "method": cert.method,
               "cells": [{"label": c.label, "A": _listed(c.A), "a": _listed(c.a)} for c in system.cells],
               "verified": None, "sliding": [], "decay_rate": 0.0}
    doc.update({
        "status": cert.status, "reason": cert.reason, "refinements": cert.refinements,
        "margin": _finite(cert.margin), "solve_seconds": _finite(cert.solve_seconds),
        "solver": _plain(cert.solver),
        "verified": None if cert.verification is None else _plain(cert.verification.to_dict()),
        "k_range": list(cert.k_range), "damping_range": list(cert.damping_range),
        "vertices": [list(v) for v in cert.vertices],
        "witness": None if cert.witness is None else _plain(cert.witness.to_dict()),
        "pieces": [{"k_range": list(p.k_range), "status": p.status, "reason": p.reason,
                    "refinements": p.refinements, "margin": _finite(p.margin)} for p in cert.pieces],
    })
    if cert.method == "polynomial":
        doc["polynomial"] = [_plain(p.polynomial.to_dict()) for p in (cert.pieces or (cert,))
                             if p.polynomial is not None]
    if search is not None:
        doc["k_search"] = {key: _finite(val) if isinstance(val, float) else _plain(val)
                           for key, val in search.to_dict().items()}
    return doc


def _certify_pwq_robust(*, controller, Kc, Ti, K, D, k, xc, xr, system, method, solver, refine,
                        decay_rate, max_rate, k_range, damping_range, max_k, max_pieces, model,
                        as_json, degree=4) -> None:
    """``certify pwq --k-range``: one Lyapunov function for a range of contacts (exits)."""
    from ..analysis import check_solver

    with _errors_exit_2(), flags_named(_ROBUST_FLAGS):
        if k_range is None:
            given = [f for f, on in (("--damping-range", damping_range is not None), ("--max-k", max_k),
                                     ("--max-pieces", max_pieces != 1)) if on]
            raise ParameterError(f"{', '.join(given)} without --k-range: give --k-range KMIN KMAX")
        if k is not None:
            raise ParameterError(f"--wall-stiffness = {k} and --k-range = {k_range[0]} {k_range[1]}: "
                                 "give one of them")
        if system is not None:
            raise ParameterError(f"--system and --k-range: a range of contacts needs the impedance loop's "
                                 "parameters (--controller ...), not a system file")
        if decay_rate != 0 or max_rate:
            raise ParameterError("--decay-rate/--max-decay-rate and --k-range: a robust certificate "
                                 "proves plain decrease (give one of them)")
        if method not in ("quadratic", "piecewise", "polynomial"):
            raise ParameterError(f"--method = {method!r}: expected quadratic, piecewise or polynomial")
        solver = check_solver(solver)
        if refine < 0:
            raise ParameterError(f"--refine = {refine}: expected an integer >= 0")
        if max_pieces < 1:
            raise ParameterError(f"--max-pieces = {max_pieces}: expected an integer >= 1")
        if controller not in ("p", "pi"):
            raise ParameterError(f"--controller = {controller!r}: expected p or pi")
        loop_args = {"--Kc": Kc, "--stiffness": K, "--damping": D, "--xc": xc, "--xr": xr}
        missing = [name for name, value in loop_args.items() if value is None]
        if controller == "pi" and Ti is None:
            missing.append("--Ti")
        if missing:
            raise ParameterError(f"missing {', '.join(missing)} for --controller {controller}")
        if controller == "p" and Ti is not None:
            raise ParameterError(f"--Ti = {Ti}: P control has no integral time (use --controller pi)")
        from .. import analysis

        loop = analysis.impedance_contact_loop(_model(model), controller=controller, Kc=Kc, K=K, D=D,
                                               xc=xc, xr=xr, Ti=Ti)
        c_range = (0.0, 0.0) if damping_range is None else tuple(damping_range)
        kw = dict(method=method, solver=solver, refine=refine, max_pieces=max_pieces)
        if method == "polynomial":
            kw["degree"] = degree
        search = None
        if max_k:
            search = analysis.max_certified_k(loop, k_range[0], damping_range=c_range,
                                              k_upper=k_range[1], **kw)
            cert = search.certificate
        else:
            cert = analysis.certify_robust(loop, k_range, c_range, **kw)
        doc = robust_document(cert, loop, search)
    ok = bool(cert.certified) if search is None else math.isfinite(search.k_max)
    if as_json:
        typer.echo(json.dumps(doc, allow_nan=False))
    else:
        _print_pwq(doc)
        console = _console()
        console.print(escape(f"k in [{_fmt(doc['k_range'][0])}, {_fmt(doc['k_range'][1])}] N/rad, "
                             f"c in [{_fmt(doc['damping_range'][0])}, {_fmt(doc['damping_range'][1])}] "
                             f"N s/rad: {doc['status']}"))
        ver = doc.get("verified") or {}
        if ver:
            console.print(escape(f"verification {'passed' if ver.get('passed') else 'FAILED'}: "
                                 f"{len(ver.get('corners', []))} corners, "
                                 f"{len(ver.get('interior', []))} points inside, contact cell Hurwitz "
                                 f"on {ver.get('hurwitz_grid')} grid points (max real part "
                                 f"{_fmt(ver.get('hurwitz_max_real'))})"))
        if search is not None:
            ks = doc["k_search"]
            console.print(escape(f"largest certified KMAX {_fmt(ks['k_max'])} N/rad (not certified at "
                                 f"{_fmt(ks['k_failed'])}; Hurwitz limit of the contact cell "
                                 f"{_fmt(ks['hurwitz_limit'])}; {ks['solves']} searches)"))
    raise typer.Exit(code=0 if ok else 1)


def _print_pwq(doc: dict[str, Any]) -> None:
    console = _console()
    table = Table("cell", "A", "a", title=escape(f"certify pwq ({doc['method']}): {doc['status']}"))
    for i, cell in enumerate(doc["cells"]):
        A = "\n".join("[" + ", ".join(_fmt(x) for x in row) + "]" for row in cell["A"])
        table.add_row(escape(str(cell.get("label") or i + 1)), escape(A),
                      escape("[" + ", ".join(_fmt(x) for x in cell["a"]) + "]"))
    console.print(table)
    if doc.get("reason"):
        console.print(escape(f"{doc['status']}: {doc['reason']}"))
    ver = doc["verified"] if isinstance(doc["verified"], dict) else {}
    lmis = ver.get("lmi_eigenvalues") or {}
    if lmis:
        # only a solved problem has a verification to summarise
        failed = [name for name, item in lmis.items()
                  if isinstance(item, dict) and not item.get("passed")]
        summary = [f"verification {'passed' if ver.get('passed') else 'FAILED'}",
                   f"{len(lmis) - len(failed)}/{len(lmis)} LMIs"]
        for key, label in (("continuity_error", "continuity error"),
                           ("gradient_jump", "grad V jump on sliding facets"),
                           ("sampled_V_min", "min V/|x|^2"), ("sampled_dV_max", "max dV/dt/|x|^2")):
            if key in ver:
                summary.append(f"{label} {_fmt(ver[key])}")
        console.print(escape("; ".join(summary) + (f" (failed: {', '.join(failed)})" if failed else "")))
    console.print(f"margin {_fmt(doc.get('margin'))}; refinements {doc.get('refinements', 0)}; "
                  f"solve time {_fmt(doc['solve_seconds'])} s")
    search = doc.get("decay_rate_search")
    if search:
        console.print(f"largest certified decay rate {_fmt(search['alpha'])} 1/s "
                      f"(not certified at {_fmt(search['alpha_failed'])}; {search['solves']} searches)")
    elif doc.get("decay_rate") and doc["status"] == "certified":
        console.print(f"decay rate {_fmt(doc['decay_rate'])} 1/s: V(t) <= exp(-{_fmt(doc['decay_rate'])} t) V(0)")
    elif doc.get("decay_rate"):
        console.print(f"decay rate {_fmt(doc['decay_rate'])} 1/s asked for: not shown")


# the Popov table: what each number is, with its unit (the JSON keeps the bare keys)
_POPOV_LABELS = {
    "c": "force scaling c = (l1 + l3)/K (Nm/N)",
    "slope": "sector slope c k of the contact (Nm/rad)",
    "kmax": "Popov limit kmax on c k (Nm/rad)",
    "multiplier": "Popov multiplier q (s)",
    "kmax_lmi": "kmax by the KYP LMI (Nm/rad)",
    "relative_difference": "sweep vs LMI kmax, relative difference (-)",
    "circle_kmax": "circle-criterion limit (Nm/rad)",
    "hurwitz_kmax": "Hurwitz limit, linear contact (Nm/rad)",
    "margin": "margin kmax / (c k) (-)",
    "certified": "certified (c k < kmax)",
}
_SEPARATION_LABELS = {
    "positive_definite": "P and Q positive definite (both margins > threshold)",
    "verified": "verified (residuals recomputed)",
    "margin_P": "margin of P: smallest eigenvalue, unit diagonal (-)",
    "margin_Q": "margin of Q: smallest eigenvalue, unit diagonal (-)",
    "threshold": "threshold: max(rtol, 10 x largest residual) (-)",
}


@certify_app.command("popov", cls=renamed_flags({**WEIGHT_RENAMES, "--k": "--wall-stiffness"}))
def certify_popov_command(
    K: _WeightK,
    D: _WeightD,
    R: _WeightR = 1000.0,
    k: Annotated[float, typer.Option("--wall-stiffness", help=f"{_WALL_HELP}; thesis: 5.")] = 5.0,
    q3: _WeightQ3 = 0.01,
    q4: _WeightQ4 = 0.01,
    solver: _SolverOption = "CLARABEL",
    plot: Annotated[Optional[Path], typer.Option(
        "--plot", metavar="FILE.png", callback=output_file_option,
        help="Also write the Popov plot (Fig 6.2); its folder must exist.")] = None,
    model: _ModelOption = None,
    as_json: _JsonOption = False,
    overwrite: OverwriteOption = False,
) -> None:
    """Popov criterion for the contact loop of (6.8): kmax, its multiplier and the slope c k (Fig 6.2)."""
    from ..analysis import check_solver, impedance_popov, plot_popov

    with _errors_exit_2(), flags_named(_WEIGHT_FLAGS):
        solver = check_solver(solver)
        if not K > 0:
            raise ParameterError(f"--weight-K = {K!r}: expected a number > 0 (c = (l1 + l3)/K, eq. (6.8))")
        result = impedance_popov(_model(model), K, D, R, q3, q4, k=k, solver=solver)
        doc = result.to_dict()
        if plot is not None:
            from .._core.io import atomic_write_bytes
            from ..report import figure_png

            atomic_write_bytes(plot, figure_png(plot_popov(result)))
    if as_json:
        typer.echo(json.dumps(doc, allow_nan=False))
    else:
        table = Table("quantity (unit)", "value", title=escape(
            f"Popov criterion, weights K = {K:g}, D = {D:g}, R = {R:g}, wall k = {k:g} N/rad: "
            f"{doc['status']}"))
        for name, label in _POPOV_LABELS.items():
            value = doc.get(name)
            table.add_row(escape(label), escape(str(value) if isinstance(value, bool) else _fmt(value)))
        _console().print(table)
    raise typer.Exit(code=0 if doc["certified"] and doc["status"] != "numerical trouble" else 1)


@certify_app.command("separation", cls=renamed_flags(WEIGHT_RENAMES))
def certify_separation_command(
    K: _WeightK,
    D: _WeightD,
    R: _WeightR = 1000.0,
    q3: _WeightQ3 = 0.01,
    q4: _WeightQ4 = 0.01,
    observer: Annotated[str, typer.Option(
        "--observer", metavar="SPEC", help=f"{_OBSERVER_SYNTAX} (Appendix B.4: butterworth:110).")
    ] = "butterworth:110",
    Ts: Annotated[float, typer.Option("--Ts", help="Sample period of the observer (s).")] = 0.005,
    model: _ModelOption = None,
    as_json: _JsonOption = False,
) -> None:
    """The separation certificate of observer-based LQR feedback, (6.4)-(6.7), Appendix B.4."""
    import numpy as np

    from .._core import validate as _validate
    from .. import control as design
    from ..analysis import separation_certificate

    with _errors_exit_2(), flags_named(_WEIGHT_FLAGS):
        Ts = _validate.positive("--Ts", Ts)
        obs = parse_observer(observer)
        m = _model(model)
        feedback = design.lqr_design(m, K, D, R, q3, q4)
        try:
            if obs["method"] == "butterworth":
                est = design.butterworth_observer(m, obs["radius"], Ts=Ts)
            else:
                est = design.kalman_observer(m, obs["process_noise"], obs["measurement_noise"], Ts=Ts)
        except (ValueError, np.linalg.LinAlgError) as exc:
            raise ParameterError(f"--observer = {observer!r}: {exc}") from None
        cert = separation_certificate(m, feedback, est)
        verified = cert.verify()
        doc = {"positive_definite": cert.positive_definite, "verified": verified,
               "margin_P": cert.margin_P, "margin_Q": cert.margin_Q,
               "min_eigenvalue_P": cert.min_eigenvalue_P, "min_eigenvalue_Q": cert.min_eigenvalue_Q,
               "threshold": cert.threshold, "residuals": cert.residuals,
               "K": feedback.K, "D": feedback.D, "R": feedback.R, "observer": obs,
               "observer_poles": _pairs(est.poles), "closed_loop_poles": _pairs(feedback.closed_loop_poles)}
        doc = _plain(doc)
    if as_json:
        typer.echo(json.dumps(doc, allow_nan=False))
    else:
        table = Table("quantity", "value", title=escape(
            f"separation certificate (6.4)-(6.7): {'holds' if verified else 'does not hold'}"))
        for name, label in _SEPARATION_LABELS.items():
            value = doc[name]
            table.add_row(escape(label), escape(str(value) if isinstance(value, bool) else _fmt(value)))
        for name, value in doc["residuals"].items():
            table.add_row(escape(f"{name} residual"), _fmt(value))
        _console().print(table)
    raise typer.Exit(code=0 if verified else 1)


# the passivity table: what each number is, with its unit (the JSON keeps the bare keys)
_PASSIVITY_LABELS = {
    "margin": "min Re Y(jw), sweep (rad/(N s))",
    "frequency": "at w (rad/s)",
    "lmi_margin": "lower bound on min Re Y, KYP LMI (rad/(N s))",
    "agree": "sweep and LMI agree",
    "hurwitz": "loop Hurwitz in free space",
    "passive": "passive (stable against every passive environment)",
}


@certify_app.command("passivity")
def certify_passivity_command(
    controller: Annotated[Optional[str], typer.Option(
        "--controller", metavar="{p,pi,observer}",
        help="P (5.3)/(5.8) or PI (5.4)/(5.9) impedance control, or observer-based impedance "
             "control (6.8).")] = None,
    Kc: Annotated[Optional[float], typer.Option("--Kc", help="Regulator gain (Nm/N), p and pi.")] = None,
    Ti: Annotated[Optional[float], typer.Option("--Ti", help="Integral time (s), pi only.")] = None,
    K: Annotated[Optional[float], typer.Option(
        "--stiffness", help="Desired stiffness K of the impedance law (N/rad), eq. (5.2); p and pi.")] = None,
    D: Annotated[Optional[float], typer.Option(
        "--damping", help="Desired damping D of the impedance law (N s/rad), eq. (5.2); p and pi.")] = None,
    weight_K: Annotated[Optional[float], typer.Option(
        "--weight-K", help="LQR weight on the motor position (the thesis' K), observer only.")] = None,
    weight_D: Annotated[Optional[float], typer.Option(
        "--weight-D", help="LQR weight on the motor velocity (the thesis' D), observer only.")] = None,
    weight_R: Annotated[float, typer.Option("--weight-R", help="LQR weight on the torque.")] = 1000.0,
    q3: Annotated[float, typer.Option("--weight-q3", help="LQR weight on the arm position.")] = 0.01,
    q4: Annotated[float, typer.Option("--weight-q4", help="LQR weight on the arm velocity.")] = 0.01,
    observer: Annotated[str, typer.Option(
        "--observer", metavar="SPEC", help=f"{_OBSERVER_SYNTAX}, observer only (Appendix B.4: butterworth:110).")
    ] = "butterworth:110",
    Ts: Annotated[float, typer.Option("--Ts", help="Sample period of the observer (s).")] = 0.005,
    xc: Annotated[float, typer.Option("--xc", help="Surface position (rad); Y does not depend on it.")] = 7.0,
    xr: Annotated[float, typer.Option("--xr", help="Position reference (rad); Y does not depend on it.")] = 10.0,
    lever_arm: Annotated[float, typer.Option(
        "--lever-arm", metavar="M",
        help="Lever arm through which the contact force loads the arm (m); 0: the thesis' analysis "
             "model, the force reaches the controller only.")] = 0.0,
    solver: _SolverOption = "CLARABEL",
    model: _ModelOption = None,
    as_json: _JsonOption = False,
) -> None:
    """Passivity of the loop's driving-point admittance: stable against every passive environment?

    A frequency sweep and the positive-real (KYP) LMI, which must agree (Colgate and
    Hogan 1988); when not passive, a destabilising mass-spring-damper, confirmed by
    simulation. Exit status 0: passive, 1: not passive (or not certified), 2: bad input.
    """
    from .. import analysis

    flags = {**_LOOP_FLAGS, "lever_arm": "--lever-arm", "R": "--weight-R", "q3": "--weight-q3",
             "q4": "--weight-q4", "Ts": "--Ts"}
    with _errors_exit_2(), flags_named(flags):
        solver = analysis.check_solver(solver)
        impedance = {"--Kc": Kc, "--Ti": Ti, "--stiffness": K, "--damping": D}
        weights = {"--weight-K": weight_K, "--weight-D": weight_D}
        m = _model(model)
        if controller in ("p", "pi"):
            stray = [name for name, value in weights.items() if value is not None]
            if stray:
                raise ParameterError(f"{', '.join(stray)}: LQR weights are for --controller observer, "
                                     f"not {controller}")
            missing = [name for name in ("--Kc", "--stiffness", "--damping") if impedance[name] is None]
            if controller == "pi" and Ti is None:
                missing.append("--Ti")
            if missing:
                raise ParameterError(f"missing {', '.join(missing)} for --controller {controller}")
            if controller == "p" and Ti is not None:
                raise ParameterError(f"--Ti = {Ti}: P control has no integral time (use --controller pi)")
            loop = analysis.impedance_contact_loop(m, controller=controller, Kc=Kc, K=K, D=D, xc=xc, xr=xr,
                                                   Ti=Ti, lever_arm=lever_arm)
        elif controller == "observer":
            import numpy as np

            from .._core import validate as _validate
            from .. import control as design

            stray = [name for name, value in impedance.items() if value is not None]
            if stray:
                raise ParameterError(f"{', '.join(stray)}: chapter-5 gains are for --controller p or pi; "
                                     "the observer law takes --weight-K, --weight-D")
            missing = [name for name, value in weights.items() if value is None]
            if missing:
                raise ParameterError(f"missing {', '.join(missing)} for --controller observer")
            if not weight_K > 0:
                raise ParameterError(f"--weight-K = {weight_K!r}: expected a number > 0")
            Ts = _validate.positive("--Ts", Ts)
            obs = parse_observer(observer)
            feedback = design.lqr_design(m, weight_K, weight_D, weight_R, q3, q4)
            try:
                if obs["method"] == "butterworth":
                    est = design.butterworth_observer(m, obs["radius"], Ts=Ts)
                else:
                    est = design.kalman_observer(m, obs["process_noise"], obs["measurement_noise"], Ts=Ts)
            except (ValueError, np.linalg.LinAlgError) as exc:
                raise ParameterError(f"--observer = {observer!r}: {exc}") from None
            loop = analysis.observer_contact_loop(m, feedback, est, xc=xc, xr=xr, lever_arm=lever_arm,
                                                  observer_lever_arm=lever_arm)
        else:
            raise ParameterError(f"--controller = {controller!r}: expected p, pi or observer")
        result = analysis.passivity(loop, solver=solver)
        doc = {"controller": controller, "lever_arm": lever_arm, **result.to_dict()}
    if as_json:
        typer.echo(json.dumps(doc, allow_nan=False))
    else:
        table = Table("quantity (unit)", "value", title=escape(
            f"passivity of the driving-point admittance, {controller}: {doc['status']}"))
        for name, label in _PASSIVITY_LABELS.items():
            value = doc.get(name)
            table.add_row(escape(label), escape(str(value) if isinstance(value, bool) else _fmt(value)))
        console = _console()
        console.print(table)
        witness = doc.get("witness")
        if witness:
            console.print(escape(
                f"witness: {witness['describe']}; growth rate {_fmt(witness['growth_rate'])} 1/s, simulated "
                f"{_fmt(witness['simulated_rate'])} 1/s over {_fmt(witness['duration'])} s "
                f"({'confirmed' if witness['confirmed'] else 'NOT confirmed'})"))
        console.print(escape(doc["reason"]))
    raise typer.Exit(code=0 if result.passive else 1)


# --- map: certified regions beside simulated outcomes -------------------------------------

_AXIS_HELP = "a number, a list a,b,c, START:STOP:NUM or START:STOP:NUM:log"
#: kind -> {flag: the parameter of forcekit.analysis's MapSpec}
_MAP_FLAGS = {
    "pwq": {"--Kc": "Kc", "--Ti": "Ti", "--stiffness": "K", "--damping": "D", "--wall-stiffness": "k",
            "--xc": "xc", "--xr": "xr"},
    "popov": {"--weight-K": "K", "--weight-D": "D", "--weight-R": "R", "--wall-stiffness": "k",
              "--xc": "xc", "--xr": "xr"},
}


@app.command("map", cls=with_safe_gains(renamed_flags({"--R": "--weight-R", "--k": "--wall-stiffness"})))
def map_command(
    kind: Annotated[str, typer.Argument(metavar="KIND", help="pwq (chapter-5 impedance, Lyapunov) "
                                                             "or popov (observer-based (6.8), Popov); "
                                                             "safe-gains has its own flags: "
                                                             "forcekit map safe-gains --help.")],
    out: Annotated[Path, typer.Option("--out", metavar="DIR",
                                      help="Folder (created) for map.png, map.csv, map.json and the store.")],
    controller: Annotated[Optional[str], typer.Option("--controller", metavar="{p,pi}",
                                                      help="pwq: P or PI control.")] = None,
    Kc: Annotated[Optional[str], typer.Option("--Kc", help=f"pwq: regulator gain; {_AXIS_HELP}.")] = None,
    Ti: Annotated[Optional[str], typer.Option("--Ti", help=f"pwq: integral time (s); {_AXIS_HELP}.")] = None,
    K: Annotated[Optional[str], typer.Option(
        "--stiffness", help=f"pwq: desired stiffness (N/rad); {_AXIS_HELP}.")] = None,
    D: Annotated[Optional[str], typer.Option(
        "--damping", help=f"pwq: desired damping (N s/rad); {_AXIS_HELP}.")] = None,
    weight_K: Annotated[Optional[str], typer.Option(
        "--weight-K", help=f"popov: LQR weight on the motor position; {_AXIS_HELP}.")] = None,
    weight_D: Annotated[Optional[str], typer.Option(
        "--weight-D", help=f"popov: LQR weight on the motor velocity; {_AXIS_HELP}.")] = None,
    R: Annotated[Optional[str], typer.Option(
        "--weight-R", help=f"popov: LQR weight on the torque; {_AXIS_HELP}.")] = None,
    k: Annotated[Optional[str], typer.Option("--wall-stiffness", help=f"{_WALL_HELP}; {_AXIS_HELP}.")] = None,
    xc: Annotated[Optional[str], typer.Option("--xc", help=f"Surface (rad); {_AXIS_HELP}.")] = None,
    xr: Annotated[Optional[str], typer.Option("--xr", help=f"Reference (rad); {_AXIS_HELP}.")] = None,
    method: Annotated[Optional[str], typer.Option(
        "--method", help="pwq: quadratic or piecewise; popov: sweep or both.")] = None,
    solver: _SolverOption = "CLARABEL",
    duration: Annotated[Optional[float], typer.Option("--duration", help="Simulated time (s).")] = None,
    executor: Annotated[str, typer.Option(
        "--executor", metavar="{process,dask,serial}",
        help="Local processes, a Dask cluster (--scheduler, or a local one), or this process.")] = "process",
    workers: Annotated[int, typer.Option("--workers", help="Processes (local or local Dask cluster).")] = 2,
    scheduler: Annotated[Optional[str], typer.Option(
        "--scheduler", metavar="ADDRESS", help="A running Dask scheduler, e.g. tcp://host:8786.")] = None,
    store: Annotated[Optional[Path], typer.Option(
        "--store", metavar="FILE", help="JSON-lines store of finished points (default OUT/map.jsonl); "
                                        "an existing file must be a map store; its folder must exist.")] = None,
    resume: Annotated[bool, typer.Option("--resume/--no-resume",
                                         help="Reuse the points already in the store.")] = True,
    progress: Annotated[Optional[bool], typer.Option(
        "--progress/--no-progress", help="Progress bar (default: when stderr is a terminal).")] = None,
    model: _ModelOption = None,
    as_json: _JsonOption = False,
    overwrite: OverwriteOption = False,
    old_K: Annotated[Optional[str], typer.Option("--K", hidden=True)] = None,
    old_D: Annotated[Optional[str], typer.Option("--D", hidden=True)] = None,
) -> None:
    """Certify every point of a parameter grid and simulate it; write OUT/map.png and OUT/map.csv."""
    from .._core.io import atomic_write_bytes, atomic_write_text, join_under, output_folder, require_parent
    from ..analysis import check_solver
    from ..studies import MAP_KINDS, MapSpec, check_store, parse_axis, run_map

    with _errors_exit_2(), flags_named({v: k for k, v in _MAP_FLAGS.get(kind, {}).items()}):
        if kind not in MAP_KINDS:
            raise ParameterError(f"KIND = {kind!r}: expected one of {', '.join(MAP_KINDS)}")
        if executor not in ("process", "dask", "serial"):
            raise ParameterError(f"--executor = {executor!r}: expected process, dask or serial")
        if workers < 1:
            raise ParameterError(f"--workers = {workers}: expected an integer >= 1")
        solver = check_solver(solver)
        flags = _MAP_FLAGS[kind]
        given = {"--Kc": Kc, "--Ti": Ti, "--stiffness": K, "--damping": D, "--weight-K": weight_K,
                 "--weight-D": weight_D, "--weight-R": R, "--wall-stiffness": k, "--xc": xc, "--xr": xr}
        for old, text in (("--K", old_K), ("--D", old_D)):
            if text is not None:       # --K/--D meant the stiffness for pwq, the weight for popov
                new = "--stiffness" if (kind, old) == ("pwq", "--K") else \
                      "--damping" if kind == "pwq" else old.replace("--", "--weight-")
                typer.echo(f"warning: {old} is deprecated; use {new} (the old spelling goes in the "
                           "next release)", err=True)
                if given[new] is not None:
                    raise ParameterError(f"{old} and {new}: the same parameter twice; give {new}")
                given[new] = text
        axes, fixed = {}, {"solver": solver}
        for flag, text in given.items():
            if text is None:
                continue
            if flag not in flags:
                raise ParameterError(f"{flag}: not a parameter of a {kind!r} map "
                                     f"(those are {', '.join(flags)})")
            name = flags[flag]
            values = parse_axis(flag[2:], text)
            if len(values) > 1:
                axes[name] = values
            else:
                fixed[name] = values[0]
        if not axes:
            example = "--stiffness 1:20:10" if kind == "pwq" else "--weight-K 1:100:10"
            raise ParameterError(f"no axis: give at least one parameter as a range or list, e.g. {example}")
        if controller is not None:
            if kind != "pwq":
                raise ParameterError("--controller: only for a pwq map")
            fixed["controller"] = controller
        if method is not None:
            fixed["method"] = method
        if duration is not None:
            fixed["duration"] = duration
        spec = MapSpec(kind, axes, fixed, model=_model(model))
        if len(axes) > 2:
            raise ParameterError(f"{len(axes)} axes ({', '.join(axes)}): the figure shows at most two")
        if store is not None:
            require_parent(store, option="--store")    # an existing store is resumed
        names = ("map.png", "map.csv", "map.json")
        with output_folder(out, overwrite=overwrite, names=names):
            store = store or join_under(out, "map.jsonl")
            check_store(store, option="--store")
            show = sys.stderr.isatty() if progress is None else progress
            smap = run_map(spec, store=store, resume=resume, executor=executor,
                           workers=workers, scheduler=scheduler, progress=show)
            from ..report import figure_png, plot_map

            figure, csv_table, doc = (join_under(out, name) for name in names)
            atomic_write_bytes(figure, figure_png(plot_map(smap)))
            smap.to_csv(csv_table)
            summary = {"kind": kind, "points": spec.size, "computed": smap.computed, "reused": smap.reused,
                       "seconds": smap.seconds, "counts": smap.counts, "figure": str(figure),
                       "table": str(csv_table), "store": str(smap.store)}
            atomic_write_text(doc, json.dumps(_plain({**spec.to_dict(), **summary}), indent=2) + "\n")
    if as_json:
        typer.echo(json.dumps(_plain(summary), allow_nan=False))
        return
    table = Table("outcome (certificate / simulation)", "points",
                  title=escape(f"forcekit map {kind}: {spec.size} points, {smap.computed} computed, "
                               f"{smap.reused} reused, {smap.seconds:.1f} s"))
    for name, count in smap.counts.items():
        table.add_row(escape(name), str(count))
    console = _console()
    console.print(table)
    console.print(escape(f"figure: {out / 'map.png'}; table: {out / 'map.csv'}"))
