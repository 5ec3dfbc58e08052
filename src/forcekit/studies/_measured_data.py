"""The measured data sets in the report: EMPS (IDIM-LS) and the DaISy robot arm (ARX/ARMAX).

Registered as the scenario ``measured-data``.  It runs only what the data folder
holds (``FORCEKIT_DATA``, else ``../shared/data`` beside the project): a data
set that is absent makes its checks *skipped*, each naming the files it looked
for and how to point ``FORCEKIT_DATA`` at them, and the report counts them.

References
----------
A. Janot, M. Gautier, M. Brunot, "Data set and reference models of EMPS",
Workshop on Nonlinear System Identification Benchmarks, 2019;
B. De Moor (ed.), DaISy: Database for the Identification of Systems, KU Leuven,
entry 96-009 (flexible robot arm).
"""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path
from typing import Any


from ..identification import ARMAX, ARX, IODataset, RigidJointIDIM, load_emps, simulate_emps
from ..studies import CheckResult, ScenarioOutcome, within_tolerance
from ._figure_specs import FigureSpec

__all__ = ["MeasuredDataStudy", "data_directory"]

NAME = "measured-data"


def data_directory() -> Path:
    """``FORCEKIT_DATA``, else ``../shared/data`` beside the project folder."""
    env = os.environ.get("FORCEKIT_DATA")
    return Path(env) if env else Path(__file__).resolve().parents[3] / ".." / "shared" / "data"


_CRITERION = ("a criterion of this project on a public benchmark data set, not a thesis number "
              "(the thesis' own measurements are not published)")
_EMPS_CHECKS = (("IDIM-LS relative errors below 10 %", "EMPS", "max relative error", {"bound": 10.0},
                 "issue: IDIM-LS on EMPS"),
                ("closed-loop simulation follows the pulses file", "EMPS pulses", "position fit",
                 {"min": 95.0}, "issue: validate by closed-loop simulation on the pulses file"))
_ARM_CHECKS = tuple((f"{label} simulates the validation half", "DaISy robot arm", "simulation fit",
                     {"min": 90.0}, "order chosen by validation fit (tests/identification)")
                    for label in ("ARX [8 8 1]", "ARMAX [8 8 2 1]"))


def _check(spec: tuple, value: float) -> CheckResult:
    id_, run, quantity, tolerance, source = spec
    return CheckResult(id_, NAME, quantity, float(value), None, dict(tolerance),
                       within_tolerance(float(value), None, tolerance), source, run, unit="%",
                       status="consistency", reason=_CRITERION)


def _skipped(specs: tuple, missing: list[Path], directory: Path) -> list[CheckResult]:
    reason = (f"data not found: {', '.join(str(p) for p in missing)}; set FORCEKIT_DATA to the folder "
              f"that holds emps/ and daisy/ (now {directory})")
    return [CheckResult.skipped(id_, NAME, quantity, reason, run=run, source=source, unit="%",
                                tolerance=tolerance) for id_, run, quantity, tolerance, source in specs]


class MeasuredDataStudy:
    """Identify the two measured data sets and validate the models."""

    name = NAME
    title = "Measured data: EMPS drive (IDIM-LS) and DaISy flexible robot arm (ARX/ARMAX)"
    source = "Janot et al. 2019 (EMPS); DaISy 96-009; issue: identification on real data"

    def __init__(self, directory: Path | None = None) -> None:
        self.directory = Path(directory) if directory is not None else data_directory()

    def run(self, progress: Callable[[int], Any] | None = None) -> ScenarioOutcome:
        checks: list[CheckResult] = []
        figures: list[FigureSpec] = []
        notes: list[str] = []
        emps = self.directory / "emps" / "DATA_EMPS.mat"
        pulses = self.directory / "emps" / "DATA_EMPS_PULSES.mat"
        arm = self.directory / "daisy" / "robot_arm.dat"
        if emps.is_file() and pulses.is_file():
            est = load_emps(emps)
            idim = RigidJointIDIM().fit(est.dataset())
            worst = max(idim.relative_error_.values())
            checks.append(_check(_EMPS_CHECKS[0], worst))
            val = load_emps(pulses)
            sim = simulate_emps(idim.model_, val)
            fit = sim.fit_percent(val.qm)
            checks.append(_check(_EMPS_CHECKS[1], fit))
            params = ", ".join(f"{n} = {idim.params_[n]:.4g} +- {idim.std_[n]:.2g}" for n in idim.params_)
            notes.append(f"EMPS IDIM-LS: {params} (condition number {idim.condition_number_:.3g}); "
                         f"pulses file: position fit {fit:.3f} %, max error "
                         f"{1e6 * sim.max_error(val.qm):.1f} um.")
            figures.append(FigureSpec("measured-data", "emps", {"record": val, "sim": sim}))
        else:
            checks += _skipped(_EMPS_CHECKS, [p for p in (emps, pulses) if not p.is_file()],
                               self.directory)
            notes.append(f"EMPS files not found under {self.directory}: not run (set FORCEKIT_DATA).")
        if progress is not None:
            progress(1)
        if arm.is_file():
            data = IODataset.from_text(arm, columns=(0, 1), Ts=1.0)
            est, val = data.split(data.N // 2)
            models = {"ARX [8 8 1]": ARX(8, 8, 1).fit(est), "ARMAX [8 8 2 1]": ARMAX(8, 8, 2, 1).fit(est)}
            for spec, m in zip(_ARM_CHECKS, models.values()):
                checks.append(_check(spec, m.fit_percent(val, "simulation")))
            notes.append("DaISy robot arm (Ts taken as 1 sample): first half estimation, second half "
                         "validation; " + "; ".join(
                             f"{k}: simulation fit {m.fit_percent(val, 'simulation'):.1f} %, prediction "
                             f"{m.fit_percent(val, 'prediction'):.2f} %" for k, m in models.items()) + ".")
            figures.append(FigureSpec("measured-data-robot-arm", "robot-arm", {
                "measured": val.y[:, 0],
                "simulations": tuple((label, m.simulate(val, initial="estimate"),
                                      m.fit_percent(val, "simulation")) for label, m in models.items())}))
        else:
            checks += _skipped(_ARM_CHECKS, [arm], self.directory)
            notes.append(f"DaISy robot_arm.dat not found under {self.directory}: not run "
                         "(set FORCEKIT_DATA).")
        if progress is not None:
            progress(1)
        return ScenarioOutcome(NAME, self.title, self.source, (), tuple(checks), tuple(figures),
                               notes=" ".join(notes))
