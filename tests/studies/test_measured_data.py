"""The measured-data scenario: EMPS and DaISy in the report, skipped cleanly without data."""

from __future__ import annotations

import pytest

from forcekit.studies._measured_data import MeasuredDataStudy, data_directory


def test_without_data_its_checks_are_skipped_with_the_way_to_the_data(tmp_path):
    outcome = MeasuredDataStudy(tmp_path).run()
    assert outcome.figures == () and "not found" in outcome.notes
    assert len(outcome.checks) == 4 and {c.outcome for c in outcome.checks} == {"skipped"}
    assert all("FORCEKIT_DATA" in c.reason and str(tmp_path) in c.reason for c in outcome.checks)
    assert outcome.passed  # skipped is not failed; the report counts it apart


def test_measured_data_checks_pass_when_present():
    if not (data_directory() / "emps" / "DATA_EMPS.mat").is_file():
        pytest.skip("measured data folder is absent")
    outcome = MeasuredDataStudy().run()
    ids = {c.id: c for c in outcome.checks}
    # issue: IDIM-LS on EMPS with relative errors below 10 %, and the closed-loop
    # simulation on the pulses file follows the measured position
    assert ids["IDIM-LS relative errors below 10 %"].passed
    assert ids["closed-loop simulation follows the pulses file"].value > 99.0  # fit in %
    assert all(c.passed for c in outcome.checks)
    assert "M = 9" in outcome.notes  # ~95 kg (Janot et al. 2019 report about 95 kg)
