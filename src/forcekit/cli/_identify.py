"""``forcekit identify``: black-box and grey-box models from measured data."""

from __future__ import annotations

import contextlib
import json
import math
from pathlib import Path
from typing import Annotated, Any, Optional

import typer
from rich.markup import escape
from rich.table import Table

from .._core.errors import ParameterError

from ._base import OverwriteOption, _console, _errors_exit_2, _fmt, app


# --- identify: black-box and grey-box models from measured data (chapter 4) ----------------

_IDENTIFY_STRUCTURES = {
    # structure -> (module in forcekit.identification, estimator class), or None (ARX/ARMAX here)
    "arx": None,
    "armax": None,
    "two-mass": ("._greybox", "TwoMassPEM"),
    "rigid-friction": ("._idim", "RigidJointIDIM"),
    "resolver": ("._resolver", "ResolverRippleEstimator"),
    "friction-ramp": ("._friction_id", "TorqueRampFriction"),
}
_IDENTIFY_DEFAULT_ORDERS = {"arx": (4, 4, 0, 1), "armax": (4, 2, 2, 1)}   # ARMAX: Appendix B.1
_TEXT_SUFFIXES = (".dat", ".txt", ".asc", ".tsv")


def _identify_json_number(value: Any) -> float | None:
    value = float(value)
    return value if math.isfinite(value) else None


def parse_orders(text: str, structure: str) -> tuple[int, int, int, int]:
    """``"4,2,2,1"`` -> (na, nb, nc, nk); for ARX also ``"na,nb,nk"`` (nc = 0)."""
    parts = [p.strip() for p in text.split(",")]
    try:
        values = [int(p) for p in parts]
    except ValueError:
        raise ParameterError(f"--orders = {text!r}: expected integers na,nb,nc,nk") from None
    if structure == "arx" and len(values) == 3:
        values = [values[0], values[1], 0, values[2]]
    if len(values) != 4:
        raise ParameterError(f"--orders = {text!r}: expected na,nb,nc,nk"
                             + (" (or na,nb,nk)" if structure == "arx" else ""))
    if structure == "arx" and values[2] != 0:
        raise ParameterError(f"--orders = {text!r}: nc = {values[2]}: an ARX model has no C "
                             "polynomial (nc = 0); use --structure armax")
    return tuple(values)  # type: ignore[return-value]


def parse_range(option: str, text: str | None, N: int) -> tuple[int, int] | None:
    """``"299:1400"`` -> (299, 1400): 0-based sample indices, STOP excluded (MATLAB's
    ``300:1400`` is ``299:1400``); an empty end means the record's end."""
    if text is None:
        return None
    start_text, sep, stop_text = text.partition(":")
    try:
        start = int(start_text) if start_text.strip() else 0
        stop = int(stop_text) if stop_text.strip() else N
    except ValueError:
        start = stop = -1
    if not sep or start < 0 or stop < 0:
        raise ParameterError(f"{option} = {text!r}: expected START:STOP, 0-based sample indices "
                             "(STOP excluded)")
    if not start < stop <= N:
        raise ParameterError(f"{option} = {text!r}: expected 0 <= START < STOP <= N = {N} "
                             "(samples after --decimate)")
    return start, stop


def _default_time(path: Path, suffix: str) -> str | None:
    """A time variable/column named ``t`` or ``time`` in the file, if there is one."""
    names: list[str] = []
    try:
        if suffix == ".mat":
            import scipy.io

            names = [n for n, _, _ in scipy.io.whosmat(path)]
        elif suffix == ".csv":
            with path.open(encoding="utf-8-sig") as fh:
                for line in fh:
                    if line.strip() and not line.lstrip().startswith("#"):
                        names = [c.strip() for c in line.split(",")]
                        break
        elif suffix in (".parquet", ".pq"):
            import pyarrow.parquet as pq

            names = list(pq.read_schema(path).names)
    except Exception:  # the loader itself reports what is wrong with the file
        return None
    return next((n for n in ("t", "time") if n in names), None)


def load_identification_data(path: Path, *, input: str | None = None, output: str | None = None,
                             input_scale: str | None = None, Ts: float | None = None,
                             time: str | None = None):
    """An IODataset from a .mat, .csv, .parquet or whitespace text file (by suffix)."""
    from .._core.errors import ScenarioError
    from ..identification import IODataset

    path = Path(path)
    suffix = path.suffix.lower()
    if not path.is_file():
        raise ScenarioError(f"{path}: no such data file")
    scale: float | str = 1.0
    if input_scale is not None:
        try:
            scale = float(input_scale)
        except ValueError:
            if suffix != ".mat":
                raise ParameterError(f"--input-scale = {input_scale!r}: a variable name needs a "
                                     ".mat file; expected a number") from None
            scale = input_scale
        else:
            if not math.isfinite(scale):
                raise ParameterError(f"--input-scale = {input_scale!r}: expected a finite number")
    if Ts is None and time is None:
        time = _default_time(path, suffix)
    if suffix == ".mat":
        if input is None or output is None:
            raise ParameterError(f"{path}: a .mat file holds several variables: --input and "
                                 "--output name them (EMPS: --input vir --input-scale gtau "
                                 "--output qm)")
        return IODataset.from_mat(path, input=input, output=output, time=time, Ts=Ts,
                                  input_scale=scale)
    if suffix == ".csv":
        return IODataset.from_csv(path, input=input, output=output, time=time, Ts=Ts,
                                  input_scale=scale)
    if suffix in (".parquet", ".pq"):
        return IODataset.from_parquet(path, input=input, output=output, time=time, Ts=Ts,
                                      input_scale=scale)
    if suffix in _TEXT_SUFFIXES:
        def column(option: str, value: str | None, default: int | None) -> int | None:
            if value is None:
                return default
            try:
                return int(value)
            except ValueError:
                raise ParameterError(f"{option} = {value!r}: a text table has no names: expected "
                                     "a 0-based column index") from None

        return IODataset.from_text(path, columns=(column("--input", input, 0),
                                                  column("--output", output, 1)),
                                   Ts=Ts, time=column("--time", time, None), input_scale=scale)
    raise ScenarioError(f"{path}: unknown data file type {suffix or '(no suffix)'!r}: expected "
                        f".mat, .csv, .parquet or a text table ({', '.join(_TEXT_SUFFIXES)})")


def _estimator(structure: str, orders: tuple[int, int, int, int] | None):
    import importlib

    from ..identification import ARMAX, ARX

    if structure == "arx":
        na, nb, _, nk = orders or _IDENTIFY_DEFAULT_ORDERS["arx"]
        return ARX(na, nb, nk)
    if structure == "armax":
        return ARMAX(*(orders or _IDENTIFY_DEFAULT_ORDERS["armax"]))
    module, name = _IDENTIFY_STRUCTURES[structure]
    try:
        cls = getattr(importlib.import_module(module, "forcekit.identification"), name)
    except (ImportError, AttributeError):
        raise ParameterError(f"--structure {structure}: structure {structure!r} is not available "
                             f"in this installation (no {name})") from None
    return cls()


# parameter -> what it is, with its unit, for the table (the JSON keeps the bare names)
_PARAMETER_LABELS = {
    "two-mass": {
        "J1": "motor inertia J1 (kg m^2)", "J2": "arm inertia J2 (kg m^2)",
        "k": "joint stiffness k (Nm/rad)", "d": "joint damping d (Nm s/rad)",
        "D1": "motor viscous friction D1 (Nm s/rad)", "D2": "arm viscous friction D2 (Nm s/rad)",
        "th1": "th1 = -k/J1 (1/s^2)", "th2": "th2 = -d/J1 (1/s)", "th3": "th3 = -D1/J1 (1/s)",
        "th4": "th4 = 1/J1 (1/(kg m^2))", "th5": "th5 = -D2/J2 (1/s)", "th6": "th6 = d/J2 (1/s)",
        "th7": "th7 = k/J2 (1/s^2)", "x0": "initial angle x0 (rad)",
        "noise_ratio": "noise ratio (measurement / process)",
    },
    # u and y: the units of the data's input and output columns
    "rigid-friction": {
        "M": "inertia M (u s^2/y)", "Fv": "viscous friction Fv (u s/y)", "Fc": "Coulomb friction Fc (u)",
        "Fc_pos": "Coulomb friction, moving up Fc+ (u)", "Fc_neg": "Coulomb friction, moving down Fc- (u)",
        "offset": "offset (u)",
    },
    # sec. 7.1: the output is the measured position of a constant-velocity run
    "resolver": {"a2": "ripple amplitude a2 of (7.2) (y)", "b2": "ripple phase b2 of (7.2) (rad)"},
    # sec. 7.2, Fig 7.3: input torque ramp, output measured position
    "friction-ramp": {
        "breakaway": "break-away torque (u)", "stick": "torque where it sticks again (u)",
        "coulomb": "Coulomb friction Fc, LS over the motion (u)",
        "viscous": "viscous friction Fv (u s/y)", "inertia": "inertia J (u s^2/y)",
        "stick_predicted": "stick torque predicted, Fc - rate J / Fv (u)",
    },
}
_POLYNOMIAL_LABELS = {"a": "A(q) coefficient of q^-{i} (-)", "b": "B(q) coefficient of q^-{j} (y/u)",
                      "c": "C(q) coefficient of q^-{i} (-)"}


def parameter_label(structure: str, name: str, nk: int = 0) -> str:
    """``"k"`` -> ``"joint stiffness k (Nm/rad)"``; ``"b1"`` -> ``"B(q) coefficient of q^-1 (y/u)"``.

    ``u`` and ``y`` stand for the units of the data's input and output; ``nk`` is
    the input delay of a polynomial model (b1 multiplies u(t - nk)).
    """
    labels = _PARAMETER_LABELS.get(structure, {})
    if name in labels:
        return labels[name]
    head, digits = name[:1], name[1:]
    if structure in _IDENTIFY_DEFAULT_ORDERS and head in _POLYNOMIAL_LABELS and digits.isdigit():
        i = int(digits)
        return f"{name}: " + _POLYNOMIAL_LABELS[head].format(i=i, j=i - 1 + nk)
    return name


def _named_values(est: Any, attr: str) -> dict[str, float]:
    values = getattr(est, attr)
    if isinstance(values, dict):
        return {str(k): float(v) for k, v in values.items()}
    names = getattr(est, "param_names", None) or getattr(est, "param_names_", None) \
        or [f"p{i + 1}" for i in range(len(values))]
    return {str(k): float(v) for k, v in zip(names, values)}


def identify_document(path: Path, structure: str, *, orders: str | None = None,
                      input: str | None = None, output: str | None = None,
                      input_scale: str | None = None, Ts: float | None = None,
                      time: str | None = None, decimate: int | None = None,
                      detrend: str | None = None, estimation: str | None = None,
                      validation: str | None = None) -> tuple[dict[str, Any], Any]:
    """Fit ``structure`` to a data file; return (what ``identify --json`` prints, estimator).

    Order of the preprocessing (as Henriksson 2000, Appendix B.1): decimate, detrend
    the whole record, then cut the estimation and validation windows.

    Raises
    ------
    ForcekitError
        Bad options, an unreadable or mislabelled file, NaN samples, too few samples
        for the orders, a rank-deficient regressor (the message names which).
    """
    import numpy as np

    from .._core import validate as _validate

    if structure not in _IDENTIFY_STRUCTURES:
        raise ParameterError(f"--structure = {structure!r}: expected one of "
                             f"{', '.join(_IDENTIFY_STRUCTURES)}")
    parsed_orders = None
    if orders is not None:
        if structure not in _IDENTIFY_DEFAULT_ORDERS:
            raise ParameterError(f"--orders: only for arx and armax, not {structure}")
        parsed_orders = parse_orders(orders, structure)
    if Ts is not None:
        _validate.positive("--Ts", Ts)
    if detrend is not None and detrend not in ("constant", "linear"):
        raise ParameterError(f"--detrend = {detrend!r}: expected constant or linear")
    if decimate is not None and decimate < 1:
        raise ParameterError(f"--decimate = {decimate}: expected an integer >= 1")
    estimator = _estimator(structure, parsed_orders)    # bad orders fail before the data load
    data = load_identification_data(path, input=input, output=output, input_scale=input_scale,
                                    Ts=Ts, time=time)
    if data.nu != 1 or data.ny != 1:
        raise ParameterError(f"{path}: {data.nu} inputs and {data.ny} outputs: expected one of each")
    if decimate is not None and decimate > 1:
        data = data.decimate(decimate)
    if detrend == "linear":
        data = data.detrend("constant").detrend("linear")      # dtrend(z); dtrend(z, 1)
    elif detrend == "constant":
        data = data.detrend("constant")
    est_range = parse_range("--estimation", estimation, data.N)
    val_range = parse_range("--validation", validation, data.N)
    est = data.window(*est_range) if est_range else data
    val = data.window(*val_range) if val_range else None
    estimator.fit(est)
    part = val if val is not None else est
    fits: dict[str, float | None] = {}
    for kind in ("prediction", "simulation"):
        try:
            fits[kind] = _identify_json_number(estimator.fit_percent(part, kind))
        except (AttributeError, NotImplementedError):
            fits[kind] = None
    if hasattr(estimator, "observation"):            # IDIM: the force the model reconstructs
        from ..identification import fit_percent_value

        W, force, _ = estimator.observation(part)
        fits["force"] = _identify_json_number(
            fit_percent_value(force, W @ np.array([estimator.params_[n] for n in estimator.param_names])))
    values, stds = _named_values(estimator, "params_"), _named_values(estimator, "std_")
    doc: dict[str, Any] = {
        "structure": structure,
        "data": str(path),
        "input": data.input_names[0],
        "output": data.output_names[0],
        "Ts": data.Ts,
        "params": {k: {"value": _identify_json_number(v), "std": _identify_json_number(stds.get(k, math.nan))}
                   for k, v in values.items()},
        "fit_percent": fits,
        "fit_on": "validation" if val is not None else "estimation",
        "samples": {"estimation": list(est_range or (0, data.N)),
                    "validation": list(val_range) if val_range else None},
        "noise_variance": _identify_json_number(getattr(estimator, "noise_variance_", math.nan)),
        "converged": bool(getattr(estimator, "converged_", True)),
    }
    if structure in _IDENTIFY_DEFAULT_ORDERS:
        na, nb, nc, nk = estimator.orders
        doc["orders"] = {"na": na, "nb": nb, "nc": nc, "nk": nk}
        doc["n_iter"] = estimator.n_iter_
        doc.update(A=[float(x) for x in estimator.A_], B=[float(x) for x in estimator.B_],
                   C=[float(x) for x in estimator.C_])
    model = getattr(estimator, "model_", None)
    if model is not None and hasattr(model, "theta"):
        doc["theta"] = [float(x) for x in model.theta]
    return doc, estimator


def _write_identified_model(out: Path, structure: str, estimator: Any, source: str) -> None:
    """TOML model file: forcekit.models.save_model for a two-mass joint, the polynomial format
    of forcekit.identification.save_polynomial_model for ARX/ARMAX, else (rigid-friction)
    ``[model]`` with ``structure``, ``source`` and one ``[model.params.NAME]`` table
    (``value``, ``std``) per parameter."""
    import tomli_w

    from .._core.io import atomic_write_text
    from ..identification import save_polynomial_model
    from ..models import TwoMassJoint, save_model

    if structure in _IDENTIFY_DEFAULT_ORDERS:
        save_polynomial_model(estimator, out, source=source)
        return
    model = getattr(estimator, "model_", None)
    if isinstance(model, TwoMassJoint):
        save_model(model, out, source=source)
        return
    values, stds = _named_values(estimator, "params_"), _named_values(estimator, "std_")
    table = {"structure": structure, "source": source,
             "params": {k: {"value": v, **({"std": stds[k]} if math.isfinite(stds.get(k, math.nan)) else {})}
                        for k, v in values.items()}}
    atomic_write_text(out, tomli_w.dumps({"model": table}))


@app.command("identify")
def identify_command(
    data: Annotated[Path, typer.Argument(metavar="DATA", help=".mat, .csv, .parquet or a text table "
                                                              "(.dat/.txt: whitespace columns).")],
    structure: Annotated[str, typer.Option(
        "--structure", metavar="{arx,armax,two-mass,rigid-friction,resolver,friction-ramp}",
        help="Model structure: A y = B u(t-nk) [+ C e] (MATLAB's orders), the two-mass joint "
             "(4.5) by grey-box PEM, a rigid joint with friction by IDIM-LS, the resolver ripple "
             "a2, b2 (7.2) of a constant-velocity run, or the break-away and stick levels of a "
             "torque ramp (Fig 7.3).")],
    orders: Annotated[Optional[str], typer.Option(
        "--orders", metavar="NA,NB,NC,NK",
        help="arx/armax orders na,nb,nc,nk as MATLAB's (arx: nc = 0, or na,nb,nk); default 4,4,0,1 and "
             "4,2,2,1 (the thesis' ARMAX, Appendix B.1).")] = None,
    input: Annotated[Optional[str], typer.Option(
        "--input", metavar="NAME", help="Input variable/column (a 0-based column index for a "
                                        "text table; default 0).")] = None,
    output: Annotated[Optional[str], typer.Option(
        "--output", metavar="NAME", help="Output variable/column (text table default 1).")] = None,
    input_scale: Annotated[Optional[str], typer.Option(
        "--input-scale", metavar="NUMBER|VARNAME",
        help="Factor on the input, or a scalar variable of a .mat file (EMPS: gtau).")] = None,
    Ts: Annotated[Optional[float], typer.Option(
        "--Ts", metavar="S", help="Sample time (s); default from a time variable t/time.")] = None,
    time: Annotated[Optional[str], typer.Option(
        "--time", metavar="NAME", help="Time variable/column (default t or time if present).")] = None,
    decimate: Annotated[Optional[int], typer.Option(
        "--decimate", metavar="Q", help="Keep every Q-th sample after an anti-aliasing filter.")] = None,
    detrend: Annotated[Optional[str], typer.Option(
        "--detrend", metavar="constant|linear",
        help="Remove the means (constant) or means and linear trends (linear, as dtrend).")] = None,
    estimation: Annotated[Optional[str], typer.Option(
        "--estimation", metavar="START:STOP",
        help="Estimation samples, 0-based, STOP excluded (MATLAB 300:1400 is 299:1400); "
             "default all.")] = None,
    validation: Annotated[Optional[str], typer.Option(
        "--validation", metavar="START:STOP",
        help="Validation samples; the fits are computed on them when given.")] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print one JSON object on stdout.")] = False,
    out: Annotated[Optional[Path], typer.Option(
        "--out", metavar="DIR", help="Folder (created) for DIR/model.toml, the model file that "
                                     "design --model and scenarios read (docs/formats.md; two-mass: "
                                     "forcekit.models.save_model; arx/armax: polynomials, Ts, orders, "
                                     "and whether a two-mass joint fits them).")] = None,
    overwrite: OverwriteOption = False,
) -> None:
    """Identify a model from measured data: parameters with standard deviations and the
    one-step prediction and simulation fits (%) on the validation samples."""
    import numpy as np

    from .._core.io import check_output_file, join_under, output_folder

    model_file = folder = None
    with _errors_exit_2():
        if out is not None and out.suffix.lower() == ".toml" and not out.is_dir():
            # the old meaning of --out (a file), kept one release
            typer.echo(f"warning: --out {out}: a model FILE is deprecated; give a folder (--out DIR "
                       "writes DIR/model.toml)", err=True)
            model_file = check_output_file(out, option="--out", overwrite=overwrite)
        elif out is not None:
            with output_folder(out, overwrite=overwrite, names=("model.toml",)):
                pass                     # refused now, before the fit, if it may not be written
            folder, model_file = out, join_under(out, "model.toml")
    try:
        with _errors_exit_2():
            doc, estimator = identify_document(
                data, structure, orders=orders, input=input, output=output,
                input_scale=input_scale, Ts=Ts, time=time, decimate=decimate, detrend=detrend,
                estimation=estimation, validation=validation)
            text = json.dumps(doc, allow_nan=False)
            if model_file is not None:
                with (output_folder(folder, overwrite=overwrite) if folder is not None
                      else contextlib.nullcontext()):
                    _write_identified_model(model_file, structure, estimator,
                                            source=f"forcekit identify {data.name} --structure {structure}")
    except (ValueError, np.linalg.LinAlgError) as exc:   # the numerical libraries' own errors
        typer.echo(f"error: {exc}", err=True)
        raise typer.Exit(code=2) from None
    if as_json:
        typer.echo(text)
        return
    table = Table("parameter (unit)", "value", "std",
                  title=escape(f"forcekit identify {structure}: {data.name} (u: {doc['input']}, "
                               f"y: {doc['output']})"))
    nk = doc.get("orders", {}).get("nk", 0)
    for name, p in doc["params"].items():
        table.add_row(escape(parameter_label(structure, name, nk)), _fmt(p["value"]), _fmt(p["std"]))
    console = _console()
    console.print(table)
    fits = ", ".join(f"{kind} {value:.6g} %" for kind, value in doc["fit_percent"].items()
                     if value is not None)
    console.print(escape(f"fit on {doc['fit_on']} data: {fits or '-'}"))
    if model_file is not None:
        console.print(escape(f"model: {model_file}"))
        if structure in _IDENTIFY_DEFAULT_ORDERS:
            console.print(escape(_polynomial_flow_note(model_file)))


def _polynomial_flow_note(model_file: Path) -> str:
    """What `design --model` and scenarios will make of the polynomial file just written:
    the file read back by the same loader, so the note cannot disagree with them."""
    from .._core.errors import ForcekitError
    from ._design import load_design_model

    try:
        _, fit = load_design_model(model_file)
    except ForcekitError as exc:
        return f"as a two-mass joint (design --model, scenarios): refused: {exc}"
    return f"as a two-mass joint (design --model, scenarios): fitted by (4.4)-(4.6), {fit.summary()}"
