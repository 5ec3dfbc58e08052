"""``forcekit design``: the observer-based laws of chapter 6."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Annotated, Any, Optional

import typer
from rich.markup import escape
from rich.table import Table

from .._core.errors import ParameterError

from ._base import _console, _errors_exit_2, _fmt, app, flags_named, renamed_flags


# --- design: the observer-based laws of chapter 6 -----------------------------------

design_app = typer.Typer(
    help="Design the observer-based laws of chapter 6: LQR state feedback (6.1)-(6.2) and "
         "an observer (6.3) for a joint model.",
    no_args_is_help=True,
)
app.add_typer(design_app, name="design")

# law -> (controller class in forcekit.control, the law's equation)
_LAWS: dict[str, tuple[str, str]] = {
    "impedance": ("ObserverImpedanceController", "u = -L (xhat - x_ref) - c F, eq. (6.8)"),
    "compliance": ("ObserverComplianceController", "u = -L (xhat - x_ref), eq. (6.9)"),
    "direct-force": ("ObserverDirectForceController",
                     "u = -L xhat + lr r, r from an outer PI force loop, eq. (6.10)"),
}
_OBSERVER_SYNTAX = "butterworth[:RADIUS] or kalman:PROCESS,MEASUREMENT"

# LQR weights of (6.1)-(6.2), Qc = diag(K, D, q3, q4), shared by `design` and `certify`:
# named as weights, apart from the desired stiffness and damping of chapter 5 (--stiffness)
_WeightK = Annotated[float, typer.Option(
    "--weight-K", help="LQR weight on the motor position, Qc[0,0] (the thesis' K; it sets the "
                       "servo stiffness l1 + l3).")]
_WeightD = Annotated[float, typer.Option(
    "--weight-D", help="LQR weight on the motor velocity, Qc[1,1] (the thesis' D).")]
_WeightR = Annotated[float, typer.Option("--weight-R", help="LQR weight on the torque (thesis: 1000).")]
_WeightQ3 = Annotated[float, typer.Option("--weight-q3", help="LQR weight on the arm position, Qc[2,2].")]
_WeightQ4 = Annotated[float, typer.Option("--weight-q4", help="LQR weight on the arm velocity, Qc[3,3].")]
#: the spellings before one vocabulary (--K was also the desired stiffness elsewhere)
WEIGHT_RENAMES = {"--K": "--weight-K", "--D": "--weight-D", "--R": "--weight-R",
                  "--q3": "--weight-q3", "--q4": "--weight-q4"}


def parse_observer(spec: str) -> dict[str, Any]:
    """``"butterworth:110"`` -> ``{"method": "butterworth", "radius": 110.0}``;
    ``"kalman:1e-4,1e-9"`` -> ``{"method": "kalman", "process_noise": .., "measurement_noise": ..}``.

    Only the syntax is checked here; the design functions check the values.
    """
    def bad(why: str) -> ParameterError:
        return ParameterError(f"--observer = {spec!r}: {why}: expected {_OBSERVER_SYNTAX}")

    method, _, args = spec.strip().partition(":")
    method = method.strip().lower()

    def numbers(count: int) -> list[float]:
        parts = [a.strip() for a in args.split(",")]
        if len(parts) != count or not all(parts):
            raise bad(f"{count} number{'s' if count > 1 else ''} after '{method}:'")
        try:
            return [float(a) for a in parts]
        except ValueError:
            raise bad("not a number") from None

    if method == "butterworth":
        return {"method": "butterworth", "radius": numbers(1)[0] if args.strip() else 110.0}
    if method == "kalman":
        process, measurement = numbers(2)
        return {"method": "kalman", "process_noise": process, "measurement_noise": measurement}
    raise bad(f"unknown observer {method!r}")


def _pairs(values) -> list[list[float]]:
    return [[float(complex(p).real), float(complex(p).imag)] for p in values]


def _finite(value: float) -> float | None:
    value = float(value)
    return value if math.isfinite(value) else None


def load_design_model(path: Path | None):
    """(model, fit): the joint of a model file, and the TwoMassFit when the file held a
    polynomial (ARX/ARMAX) model fitted by a two-mass joint (else None); default (4.7)."""
    import warnings

    from .._core.errors import ModelConversionWarning
    from ..models import irb2000_joint1, load_model

    if path is None:
        return irb2000_joint1(), None
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", ModelConversionWarning)
        model = load_model(path)
    fit = None
    for w in caught:
        if isinstance(w.message, ModelConversionWarning):
            fit = w.message.fit
        else:                                   # not ours to swallow
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    return model, fit


def design_document(law: str, *, K: float, D: float, R: float = 1000.0, q3: float = 0.01,
                    q4: float = 0.01, observer: str = "butterworth:110", Ts: float = 0.005,
                    model_path: Path | None = None) -> dict[str, Any]:
    """Design ``law`` and return what ``forcekit design LAW --json`` prints.

    Raises
    ------
    ForcekitError
        Bad weights, observer, period or model file (the message names which).
    """
    import numpy as np

    from .._core import validate as _validate
    from .. import control as design

    if law not in _LAWS:
        raise ParameterError(f"law = {law!r}: expected one of {', '.join(_LAWS)}")
    if law == "impedance" and not K > 0:
        raise ParameterError(f"--weight-K = {K!r}: expected a number > 0 for impedance control "
                             "(c = (l1 + l3)/K, eq. (6.8))")
    Ts = _validate.positive("--Ts", Ts)
    obs = parse_observer(observer)
    model, fit = load_design_model(model_path)   # theta magnitudes are bounded by the loader
    try:
        feedback = design.lqr_design(model, K, D, R, q3, q4)
    except np.linalg.LinAlgError as exc:        # the solvers' own, for an extreme model
        raise ParameterError(f"{model_path or 'model'}: the LQR design failed numerically ({exc}): "
                             "expected a model of a sane size") from None
    try:
        if obs["method"] == "butterworth":
            est = design.butterworth_observer(model, obs["radius"], Ts=Ts)
        else:
            est = design.kalman_observer(model, obs["process_noise"], obs["measurement_noise"], Ts=Ts)
    except (ValueError, np.linalg.LinAlgError) as exc:  # ParameterError, or the solvers' own
        raise ParameterError(f"--observer = {observer!r}: {exc}") from None
    class_name, equation = _LAWS[law]
    controller = getattr(design, class_name)(feedback, est)   # validates the pair
    return {
        "law": law,
        "equation": equation,
        "model": model.name or "TwoMassJoint",
        # a polynomial model file fitted by a two-mass joint: how well (else None)
        "model_fit": None if fit is None else {
            "residual": fit.residual, "max_error": fit.max_error, "band": list(fit.band),
            "Ts": fit.Ts, "theta": [float(x) for x in fit.model.theta]},
        "K": feedback.K, "D": feedback.D, "R": feedback.R, "q3": float(feedback.Qc[2, 2]),
        "q4": float(feedback.Qc[3, 3]), "Ts": est.Ts,
        "L": [float(x) for x in feedback.L],
        "servo_stiffness": feedback.servo_stiffness,
        # the force scaling of the law's torque term: 0 for the laws without one
        "c": _finite(controller.c) if law == "impedance" else 0.0,
        "lr": _finite(feedback.lr),
        "closed_loop_poles": _pairs(feedback.closed_loop_poles),
        "observer": obs,
        "observer_poles": _pairs(est.poles),
        "observer_gain": [float(x) for x in est.Ko],
        "observer_discrete_poles": _pairs(np.sort_complex(est.discrete_poles)),
    }


def _print_design(doc: dict[str, Any]) -> None:
    def vec(values) -> str:
        return "[" + ", ".join(f"{x:.6g}" for x in values) + "]"

    def poles(pairs) -> str:
        return ", ".join(f"{re:.5g}{im:+.5g}j" for re, im in pairs)

    obs = doc["observer"]
    obs_text = (f"butterworth, radius {obs['radius']:g} rad/s" if obs["method"] == "butterworth"
                else f"kalman, process {obs['process_noise']:g}, measurement {obs['measurement_noise']:g}")
    table = Table("quantity", "value", title=escape(f"forcekit design {doc['law']}: {doc['equation']}"))
    rows = [
        ("model", doc["model"]),
        *([("model fit (relative residual)",
            f"{100 * doc['model_fit']['residual']:.3g} % RMS, max {100 * doc['model_fit']['max_error']:.3g} % "
            f"over {doc['model_fit']['band'][0]:.3g}-{doc['model_fit']['band'][1]:.3g} rad/s")]
          if doc.get("model_fit") else []),
        ("weights", f"K = {doc['K']:g}, D = {doc['D']:g}, R = {doc['R']:g}, "
                    f"q3 = {doc['q3']:g}, q4 = {doc['q4']:g}"),
        ("L", vec(doc["L"])),
        ("servo stiffness l1 + l3 (Nm/rad)", _fmt(doc["servo_stiffness"])),
        ("c (Nm/N)", _fmt(doc["c"])),
        ("lr", _fmt(doc["lr"])),
        ("closed-loop poles (rad/s)", poles(doc["closed_loop_poles"])),
        ("observer", f"{obs_text}, Ts = {doc['Ts']:g} s"),
        ("observer poles (rad/s)", poles(doc["observer_poles"])),
        ("observer gain Ko", vec(doc["observer_gain"])),
    ]
    for name, value in rows:
        table.add_row(escape(name), escape(str(value)))
    _console().print(table)


def _design_command(law: str):
    def command(
        K: _WeightK,
        D: _WeightD,
        R: _WeightR = 1000.0,
        q3: _WeightQ3 = 0.01,
        q4: _WeightQ4 = 0.01,
        observer: Annotated[str, typer.Option(
            "--observer", metavar="SPEC",
            help=f"{_OBSERVER_SYNTAX}: Butterworth poles of radius RADIUS rad/s (Appendix B.4: "
                 "110), or a Kalman filter with torque-noise and position-noise intensities.",
        )] = "butterworth:110",
        Ts: Annotated[float, typer.Option("--Ts", help="Sample period of the observer (s).")] = 0.005,
        model: Annotated[Optional[Path], typer.Option(
            "--model", metavar="FILE",
            help="A TOML model file (docs/formats.md: a two-mass joint, or an ARX/ARMAX file of "
                 "`forcekit identify`, fitted by a two-mass joint with its residual shown); default "
                 "the thesis' eq. (4.7).",
        )] = None,
        as_json: Annotated[bool, typer.Option("--json", help="Print one JSON object on stdout.")] = False,
    ) -> None:
        with _errors_exit_2(), flags_named({"K": "--weight-K", "D": "--weight-D", "R": "--weight-R",
                                            "q3": "--weight-q3", "q4": "--weight-q4", "Ts": "--Ts"}):
            doc = design_document(law, K=K, D=D, R=R, q3=q3, q4=q4, observer=observer, Ts=Ts,
                                  model_path=model)
        if as_json:
            typer.echo(json.dumps(doc, allow_nan=False))
            return
        _print_design(doc)

    return command


_DESIGN_HELP = {
    "impedance": "Observer-based impedance control (6.8): L, c = (l1 + l3)/K, observer.",
    "compliance": "Observer-based compliance control (6.9): L and observer; c is 0 (no force term).",
    "direct-force": "Observer-based direct force control (6.10): L, lr (the inner loop's reference "
                    "gain), observer; c is 0.",
}
for _law, _help in _DESIGN_HELP.items():
    design_app.command(_law, help=_help, cls=renamed_flags(WEIGHT_RENAMES))(_design_command(_law))
