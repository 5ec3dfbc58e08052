"""The CSV reader: pyarrow.csv for the numbers, the line-by-line parser for what it refuses.

Both paths must give the same columns bit for bit, and every error still names the
file, the row and the column.
"""

from __future__ import annotations

import numpy as np
import pytest

from forcekit import ScenarioError
from forcekit.identification import IODataset
from forcekit.identification import _data_files


def read_both(path):
    """(pyarrow columns, line-by-line columns) of one file."""
    _, header, body = _data_files._csv_head(path, _data_files._read_bytes(path, "CSV"))
    return _data_files._csv_columns_arrow(header, body), _data_files._csv_columns_python(path, header, body)


def assert_same(a: dict, b: dict):
    assert list(a) == list(b)
    for name in a:
        np.testing.assert_array_equal(a[name], b[name])    # NaN where NaN, every bit else
        assert a[name].dtype == np.float64


def test_pyarrow_and_the_line_parser_agree_on_awkward_but_valid_files(tmp_path):
    rng = np.random.default_rng(5)
    x = rng.standard_normal((200, 2)) * 10.0 ** rng.integers(-300, 300, (200, 2))
    lines = [f"{float(a)!r},{b:.17g}" for a, b in x]
    lines[3] = "nan,inf"
    lines[4] = "-inf,"                                # an empty cell is NaN
    lines[7] = '"1.5",2'                              # quoted number
    lines[8] = "5e-324,-2.2250738585072014e-308"     # subnormal and the smallest normal
    lines.insert(50, "# a comment in the middle")
    lines.insert(60, "")
    path = tmp_path / "awkward.csv"
    path.write_bytes(b"\xef\xbb\xbf" + ("# lead comment\n t , u \n" + "\r\n".join(lines) + "\r\n").encode())
    arrow, python = read_both(path)
    assert_same(arrow, python)
    assert list(arrow) == ["t", "u"] and arrow["t"].size == 200
    assert np.isnan(arrow["u"][4]) and arrow["u"][3] == np.inf
    d = IODataset.from_csv(path, input="t", output="u", Ts=1.0, nan_policy="interpolate")
    assert d.N == 200


def test_a_clean_file_never_reaches_the_line_parser(tmp_path, monkeypatch):
    data = IODataset(np.arange(1000.0), np.sin(np.arange(1000.0)), 0.01,
                     input_names=("tau",), output_names=("phi",))
    path = data.to_csv(tmp_path / "d.csv")

    def refuse(*args):
        raise AssertionError("the line-by-line parser was used for a clean file")

    monkeypatch.setattr(_data_files, "_csv_columns_python", refuse)
    back = IODataset.from_csv(path)
    np.testing.assert_array_equal(back.y, data.y)
    assert back.input_names == ("tau",) and back.Ts == pytest.approx(0.01)


def test_what_pyarrow_refuses_is_read_as_float_reads_it(tmp_path):
    # spaces around numbers and underscores are float()'s, not pyarrow's
    path = tmp_path / "spaces.csv"
    path.write_text("u,y\n 1.5 ,2\n1_000,  \n3,4\n")
    d = IODataset.from_csv(path, input="u", output="y", Ts=1.0, nan_policy="interpolate")
    np.testing.assert_array_equal(d.u[:, 0], [1.5, 1000.0, 3.0])
    np.testing.assert_array_equal(d.y[:, 0], [2.0, 3.0, 4.0])


def test_errors_name_the_file_row_and_column(tmp_path):
    path = tmp_path / "bad.csv"
    path.write_text("# c\nu,y\n1,2\n# another\n3,oops\n")
    with pytest.raises(ScenarioError, match=r"bad.csv: data row 2, column 'y': 'oops' is not a number"):
        IODataset.from_csv(path, input="u", output="y", Ts=1.0)
    path.write_text("u,y\n1,2\n3\n")
    with pytest.raises(ScenarioError, match=r"data row 2 has 1 cells: expected 2"):
        IODataset.from_csv(path, input="u", output="y", Ts=1.0)
    path.write_bytes(b"u,y\n1,2\n3,\xff\n")
    with pytest.raises(ScenarioError, match="not a UTF-8 CSV file"):
        IODataset.from_csv(path, input="u", output="y", Ts=1.0)
    path.write_bytes(b"u,\xffy\n1,2\n")
    with pytest.raises(ScenarioError, match="not a UTF-8 CSV file"):
        IODataset.from_csv(path, input="u", output="y", Ts=1.0)


def test_a_repeated_header_name_keeps_the_last_column(tmp_path):
    path = tmp_path / "dup.csv"
    path.write_text("u,y,y\n1,2,5\n3,4,6\n")
    arrow, python = read_both(path)
    assert_same(arrow, python)
    np.testing.assert_array_equal(arrow["y"], [5.0, 6.0])
