"""Joint models as TOML files: what an identification writes and a design reads.

The format is one ``[model]`` table::

    [model]
    name = "IRB2000 joint 1 (thesis eq. 4.7)"   # optional free text
    source = "Henriksson 2000, eq. (4.7)"       # optional free text (provenance)
    form = "theta"                              # or "physical"
    theta = [-11476.0, -2.0, -6.0, 700.0, -7.0, 2.0, 8445.0]   # th1..th7 of (4.5)

    [model.physical]        # J1, J2 (kg m^2), k (Nm/rad), d, D1, D2 (Nm s/rad), eq. (4.1)
    J1 = 0.00142857
    ...
    reproduces_theta = false   # written by save_model: do these six give theta back?

    [model.transfer]        # K, T, zz, wz, zp, wp of eq. (4.4); informational only
    K = 700.0
    ...

``form`` says which table defines the model; without it the form is the one of
the table present (``theta`` or ``[model.physical]``; a file with both needs
``form``):

* ``form = "theta"``: the seven grey-box parameters ``theta`` (any set a free
  fit gives, also a physically inconsistent one such as (4.7)); ``[model.physical]``
  and ``[model.transfer]`` are then informational and not read.
* ``form = "physical"``: the six physical parameters in ``[model.physical]``
  (J1, J2, k, d, D1, D2; ``reproduces_theta`` is ignored); no ``theta``.

Instead of ``form`` a file may name a preset, ``preset = "irb2000_joint1"``
(thesis eq. (4.7)), with an optional ``name``.

:func:`save_model` always writes ``form = "theta"`` (exact: floats are written
with all their digits) and adds the two informational tables where they exist.

Every theta (given, or computed from the physical parameters) must be at most
:data:`MAX_THETA` in magnitude: the entries of A in (4.5) then keep the
controllability matrix and the sampled matrices exp(A Ts) representable.

The other files ``forcekit identify --out`` writes carry ``model.structure``:

* ``structure = "arx"`` or ``"armax"`` (a polynomial model, see
  :func:`forcekit.identification.save_polynomial_model`): converted to a two-mass
  joint by a fit of the transfer function (4.4)-(4.6) to the polynomial model's
  frequency response (:func:`forcekit.models.fit_two_mass`), with a
  :class:`~forcekit.ModelConversionWarning` that states the residual; refused when
  the residual exceeds ``max_residual`` (default 10 % RMS).
* ``structure = "rigid-friction"`` (IDIM-LS: M, Fv, Fc, offset): refused, a rigid
  joint has no spring and no arm inertia.

Docs: ``docs/formats.md`` has a complete example of each file.

References
----------
Henriksson 2000, eqs. (4.1) (physical parameters), (4.4) (transfer function),
(4.5) (the theta parameterisation) and (4.7) (the identified joint).
"""

from __future__ import annotations

import math
import re
import warnings
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import tomli_w

from .._core.errors import ModelConsistencyWarning, ModelConversionWarning, ParameterError, ScenarioError
from .._core.io import atomic_write_text, read_toml
from ._fit_two_mass import MAX_FIT_RESIDUAL, fit_two_mass
from ._presets import irb2000_joint1
from ._two_mass import TwoMassJoint

__all__ = ["save_model", "load_model", "model_to_mapping", "model_from_mapping", "MODEL_PRESETS",
           "MAX_THETA"]

MODEL_PRESETS: dict[str, Callable[[], TwoMassJoint]] = {"irb2000_joint1": irb2000_joint1}
PHYSICAL_KEYS = ("J1", "J2", "k", "d", "D1", "D2")
TRANSFER_KEYS = ("K", "T", "zz", "wz", "zp", "wp")
_MODEL_KEYS = {"name", "source", "form", "preset", "theta", "physical", "transfer"}
_FORMS = ("theta", "physical")
#: Largest |th_i| of (4.5) a model file may give (natural frequencies up to 1e6 rad/s):
#: beyond it A^3 B (controllability) and exp(A Ts) lose every digit or overflow.
MAX_THETA = 1e12
# th_i of (4.5) in physical parameters, for messages about [model.physical]
_THETA_RATIOS = (("k", "J1"), ("d", "J1"), ("D1", "J1"), (None, "J1"), ("D2", "J2"), ("d", "J2"),
                 ("k", "J2"))
_WAY_FORWARD = "fit the joint itself with `forcekit identify DATA --structure two-mass --out FILE`"
_POLYNOMIAL_KEYS = {"structure", "name", "source", "Ts", "orders", "A", "B", "C",
                    "noise_variance", "params"}


# --- writing -------------------------------------------------------------------

def model_to_mapping(model: TwoMassJoint, *, source: str | None = None) -> dict[str, Any]:
    """The ``{"model": {...}}`` tables :func:`save_model` writes.

    ``[model.physical]`` is left out when theta implies a negative damping or
    friction (possible for a free fit), ``[model.transfer]`` when the poles have
    no complex pair.
    """
    if not isinstance(model, TwoMassJoint):
        raise ParameterError(f"model = {model!r}: expected a TwoMassJoint")
    table: dict[str, Any] = {"name": model.name, "form": "theta",
                             "theta": [float(t) for t in model.theta]}
    if source is not None:
        if not isinstance(source, str):
            raise ParameterError(f"source = {source!r}: expected a str")
        table["source"] = source
    try:
        with warnings.catch_warnings():
            # an inconsistent theta is recorded by reproduces_theta instead
            warnings.simplefilter("ignore", ModelConsistencyWarning)
            phys = model.physical()
    except ParameterError:
        phys = None
    if phys is not None:
        table["physical"] = {**{k: float(getattr(phys, k)) for k in PHYSICAL_KEYS},
                             "reproduces_theta": model.is_consistent()}
    try:
        tp = model.transfer_parameters()
    except ParameterError:
        tp = None
    if tp is not None:
        table["transfer"] = {k: float(getattr(tp, k)) for k in TRANSFER_KEYS}
    return {"model": table}


def save_model(model: TwoMassJoint, path: str | Path, *, source: str | None = None) -> Path:
    """Write ``model`` as a TOML model file (atomically), ``form = "theta"``.

    Parameters
    ----------
    model : TwoMassJoint
    path : str or Path
        The file to write; its directory is created if needed.
    source : str, optional
        Free-text provenance stored as ``model.source``.

    Returns
    -------
    Path

    See Also
    --------
    load_model : reads the file back to an equal model.
    """
    return atomic_write_text(path, tomli_w.dumps(model_to_mapping(model, source=source)))


# --- reading -------------------------------------------------------------------

def _fail(origin: str, key: str, value: Any, expected: str) -> ScenarioError:
    return ScenarioError(f"{origin}: {key} = {value!r}: expected {expected}")


def _number(origin: str, key: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise _fail(origin, key, value, "a number")
    if not math.isfinite(value):
        raise _fail(origin, key, value, "a finite number")
    return float(value)


def _text(origin: str, table: Mapping, key: str) -> str | None:
    value = table.get(key)
    if value is not None and not isinstance(value, str):
        raise _fail(origin, f"model.{key}", value, "a string")
    return value


def _theta_model(origin: str, values: tuple[float, ...], name: str) -> TwoMassJoint:
    try:
        return TwoMassJoint.from_theta(values, name=name)
    except ParameterError as exc:
        # "TwoMassJoint.th4 = -1.0: ..." -> "model.theta[3] (th4) = -1.0: ..."
        message = re.sub(r"TwoMassJoint\.th(\d)",
                         lambda m: f"model.theta[{int(m.group(1)) - 1}] (th{m.group(1)})", str(exc))
        raise ParameterError(f"{origin}: {message}") from None


def _check_theta(origin: str, values: tuple[float, ...], phys: Mapping[str, float] | None = None) -> None:
    """Every |th_i| <= MAX_THETA, the field named as the file spells it."""
    for i, value in enumerate(values):
        if abs(value) <= MAX_THETA:
            continue
        if phys is None:
            raise ParameterError(f"{origin}: model.theta[{i}] (th{i + 1}) = {value!r}: expected "
                                 f"|th{i + 1}| <= {MAX_THETA:g} (natural frequencies up to "
                                 f"{math.sqrt(MAX_THETA):g} rad/s)")
        top, bottom = _THETA_RATIOS[i]
        ratio = f"{top}/{bottom}" if top else f"1/{bottom}"
        fields = ", ".join(f"model.physical.{f} = {phys[f]!r}" for f in (top, bottom) if f)
        raise ParameterError(f"{origin}: {fields}: {ratio} = {abs(value):.3g}: expected {ratio} "
                             f"<= {MAX_THETA:g} (th{i + 1} of (4.5); natural frequencies up to "
                             f"{math.sqrt(MAX_THETA):g} rad/s keep the sampled matrices well "
                             "conditioned)")


def _known_keys(origin: str, table: Mapping[str, Any], allowed, note: str = "") -> None:
    """ScenarioError naming the first key of ``table`` that is not ``allowed``."""
    for key in table:
        if key not in allowed:
            raise ScenarioError(f"{origin}: unknown key model.{key} = {table[key]!r}: expected one "
                                f"of {', '.join(sorted(allowed))}{note}")


def _polynomial(origin: str, table: Mapping[str, Any], structure: str, max_residual: float) -> TwoMassJoint:
    """A polynomial model file (identify --structure arx/armax) fitted by a two-mass joint."""
    _known_keys(origin, table, _POLYNOMIAL_KEYS, f" (structure = {structure!r})")
    name = _text(origin, table, "name")
    _text(origin, table, "source")
    Ts = _number(origin, "model.Ts", table.get("Ts"))
    if not Ts > 0:
        raise _fail(origin, "model.Ts", Ts, "a sample time > 0 (s)")
    polys = {}
    for key in ("A", "B"):
        value = table.get(key)
        if not isinstance(value, list) or not value:
            raise _fail(origin, f"model.{key}", value, "a list of numbers (powers of q^-1)")
        polys[key] = [_number(origin, f"model.{key}[{i}]", x) for i, x in enumerate(value)]
    if polys["A"][0] != 1.0 or len(polys["A"]) < 2:
        raise _fail(origin, "model.A", polys["A"], "[1.0, a1, ..] (a monic polynomial of order >= 1)")
    try:
        fit = fit_two_mass(polys["A"], polys["B"], Ts)
    except ParameterError as exc:
        raise ParameterError(f"{origin}: the {structure} model cannot be turned into a two-mass "
                             f"joint: {exc}; {_WAY_FORWARD}") from None
    if not fit.residual <= max_residual:
        raise ParameterError(
            f"{origin}: the {structure} model is not a two-mass joint: the best fit of (4.4)-(4.6) "
            f"leaves a {fit.summary()}, more than {100 * max_residual:g} % allowed; {_WAY_FORWARD}")
    _check_theta(origin, fit.model.theta)
    warnings.warn(ModelConversionWarning(
        f"{origin}: the {structure} model (Ts = {Ts:g} s) is used as a two-mass joint fitted to its "
        f"frequency response by (4.4)-(4.6): {fit.summary()}", fit), stacklevel=5)  # load_model's caller
    # the name says what the model is wherever it is reported
    return fit.model.with_name(f"{name or Path(origin).stem} (two-mass fit of the "
                               f"{structure} model, residual {100 * fit.residual:.3g} %)")


def _structure(origin: str, table: Mapping[str, Any], max_residual: float) -> TwoMassJoint:
    structure = table["structure"]
    if structure in ("arx", "armax"):
        return _polynomial(origin, table, structure, max_residual)
    if structure == "rigid-friction":
        raise ScenarioError(
            f"{origin}: model.structure = 'rigid-friction': a rigid joint with friction (IDIM-LS: "
            "inertia M, viscous and Coulomb friction) has no spring and no arm inertia, so it is "
            f"no two-mass joint (4.1); {_WAY_FORWARD}")
    raise _fail(origin, "model.structure", structure,
                "'arx' or 'armax' (fitted by a two-mass joint); a two-mass joint file has model.form "
                "or model.preset instead")


def model_from_mapping(data: Mapping[str, Any], *, origin: str = "<model>",
                       max_residual: float = MAX_FIT_RESIDUAL) -> TwoMassJoint:
    """Validate the parsed tables of a model file (see the module docstring).

    Parameters
    ----------
    data : mapping
        The parsed TOML.
    origin : str
        The file's name, for messages.
    max_residual : float
        Largest relative frequency-response residual of the two-mass fit to a
        polynomial (ARX/ARMAX) model that is accepted.

    Raises
    ------
    ScenarioError
        A missing, unknown or mistyped key, named with its path (``model.theta[3]``);
        a model that is no two-mass joint (``structure = "rigid-friction"``).
    ParameterError
        Values outside the model's domain (th4 <= 0, J1 <= 0, |th| > MAX_THETA, ...),
        named likewise; a polynomial model whose two-mass fit is poor.
    """
    for key in data:
        if key != "model":
            raise ScenarioError(f"{origin}: unknown key {key} = {data[key]!r}: expected only a [model] table")
    table = data.get("model")
    if table is None:
        raise ScenarioError(f"{origin}: model is missing: expected a [model] table")
    if not isinstance(table, dict):
        raise _fail(origin, "model", table, "a table")
    if "structure" in table:
        return _structure(origin, table, max_residual)
    _known_keys(origin, table, _MODEL_KEYS)
    name = _text(origin, table, "name")
    _text(origin, table, "source")
    for key in ("physical", "transfer"):
        if key in table and not isinstance(table[key], dict):
            raise _fail(origin, f"model.{key}", table[key], "a table")

    preset = table.get("preset")
    if preset is not None:
        if not isinstance(preset, str) or preset not in MODEL_PRESETS:
            raise _fail(origin, "model.preset", preset, f"one of {', '.join(MODEL_PRESETS)}")
        for key in ("form", "theta", "physical", "transfer"):
            if key in table:
                raise _fail(origin, f"model.{key}", table[key],
                            "nothing: a preset model takes only an optional name")
        model = MODEL_PRESETS[preset]()
        return model if name is None else model.with_name(name)

    form = table.get("form")
    if form is None:
        # the form is the one of the table present
        if "theta" in table and "physical" in table:
            raise ScenarioError(f"{origin}: model.form is missing and both model.theta and "
                                "[model.physical] are present: expected form = \"theta\" or "
                                "\"physical\" to say which defines the model")
        if "theta" not in table and "physical" not in table:
            raise ScenarioError(f"{origin}: model.form is missing: expected model.theta (th1..th7), "
                                "a [model.physical] table (J1, J2, k, d, D1, D2) or model.preset")
        form = "theta" if "theta" in table else "physical"
    if form not in _FORMS:
        raise _fail(origin, "model.form", form, "\"theta\" or \"physical\"")
    name = name or ""

    if form == "theta":
        theta = table.get("theta")
        if theta is None:
            raise ScenarioError(f"{origin}: model.theta is missing: expected 7 numbers th1..th7 "
                                "(form = \"theta\")")
        if not isinstance(theta, list) or len(theta) != 7:
            raise _fail(origin, "model.theta", theta, "a list of 7 numbers th1..th7")
        values = tuple(_number(origin, f"model.theta[{i}]", t) for i, t in enumerate(theta))
        _check_theta(origin, values)
        return _theta_model(origin, values, name)

    if "theta" in table:
        raise _fail(origin, "model.theta", table["theta"],
                    "nothing when form = \"physical\" (the model is [model.physical])")
    phys = table.get("physical")
    if phys is None:
        raise ScenarioError(f"{origin}: model.physical is missing: expected a table with "
                            f"{', '.join(PHYSICAL_KEYS)} (form = \"physical\")")
    for key in phys:
        if key not in (*PHYSICAL_KEYS, "reproduces_theta"):
            raise ScenarioError(f"{origin}: unknown key model.physical.{key} = {phys[key]!r}: "
                                f"expected {', '.join(PHYSICAL_KEYS)}")
    values = {}
    for key in PHYSICAL_KEYS:
        if key not in phys:
            raise ScenarioError(f"{origin}: model.physical.{key} is missing: expected a number")
        values[key] = _number(origin, f"model.physical.{key}", phys[key])
    try:
        model = TwoMassJoint.from_physical(**values, name=name)
    except ParameterError as exc:
        # "PhysicalParameters.J1 = -1.0: ..." -> "model.physical.J1 = -1.0: ..."
        message = str(exc).replace("PhysicalParameters.", "model.physical.", 1)
        raise ParameterError(f"{origin}: {message}") from None
    _check_theta(origin, model.theta, values)
    return model


def load_model(path: str | Path, *, max_residual: float = MAX_FIT_RESIDUAL) -> TwoMassJoint:
    """Read a TOML model file (format in the module docstring and ``docs/formats.md``).

    Parameters
    ----------
    path : str or Path
    max_residual : float
        For a polynomial (ARX/ARMAX) file: the largest relative RMS residual of its
        two-mass fit that is accepted (default 0.10); the fit is reported by a
        :class:`~forcekit.ModelConversionWarning` carrying the
        :class:`~forcekit.models.TwoMassFit`.

    Returns
    -------
    TwoMassJoint

    Raises
    ------
    ScenarioError
        The file is missing, unreadable, not TOML, or a key is missing, unknown
        or of the wrong type; the message names the file and the key.
    ParameterError
        A value is outside the model's domain; the message names the key. A
        polynomial model no two-mass joint fits within ``max_residual``.
    """
    return model_from_mapping(read_toml(path, "model"), origin=str(path), max_residual=max_residual)
