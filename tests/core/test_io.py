"""Atomic output: all or nothing, ordinary permissions, real suffix for writers; one rule
for every output path (a file's folder must exist, --out folders guard their writes)."""


from __future__ import annotations

import errno
import json
import os
import stat
import tempfile

import pytest

from forcekit import ParameterError
from forcekit._core.io import (MANIFEST_NAME, atomic_path, atomic_write_text, check_output_file, join_under,
                          output_folder)


def test_replaces_only_on_success(tmp_path):
    target = tmp_path / "out.json"
    atomic_write_text(target, "old")
    with pytest.raises(RuntimeError):
        with atomic_path(target) as tmp:
            tmp.write_text("half")
            raise RuntimeError("crash")
    assert target.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["out.json"]


def test_permissions_follow_umask_and_suffix_is_kept(tmp_path):
    with atomic_path(tmp_path / "fig.png") as tmp:
        assert tmp.suffix == ".png"
        tmp.write_bytes(b"x")
    mask = os.umask(0)
    os.umask(mask)
    assert stat.S_IMODE((tmp_path / "fig.png").stat().st_mode) == 0o666 & ~mask


# --- one rule for every output path ---------------------------------------------------------


def test_a_files_folder_must_exist(tmp_path):
    target = tmp_path / "missing" / "x.csv"
    with pytest.raises(ParameterError, match=r"--csv .*does not exist"):
        check_output_file(target, option="--csv")
    assert not target.parent.exists()


def test_an_existing_file_needs_overwrite(tmp_path):
    target = tmp_path / "x.csv"
    target.write_text("mine")
    with pytest.raises(ParameterError, match="--csv .*exists; pass --overwrite"):
        check_output_file(target, option="--csv")
    assert check_output_file(target, option="--csv", overwrite=True) == target


@pytest.mark.parametrize("where", ["mkstemp", "replace"])
def test_errors_name_the_path_asked_for_not_the_temporary_file(tmp_path, monkeypatch, where):
    target = tmp_path / "out.png"

    def refuse(*args, **kwargs):
        raise PermissionError(errno.EACCES, "Permission denied", str(tmp_path / ".out.tmp-abc.png"))

    monkeypatch.setattr(tempfile if where == "mkstemp" else os, where, refuse)
    with pytest.raises(PermissionError) as info:
        atomic_write_text(target, "x")
    assert info.value.filename == str(target) and ".tmp-" not in str(info.value)
    assert [p.name for p in tmp_path.iterdir()] == []


@pytest.mark.parametrize("name", ["../escaped.csv", "a/../../escaped.csv", "/tmp/abs.csv", ""])
def test_join_under_refuses_names_that_leave_the_folder(tmp_path, name):
    with pytest.raises(ParameterError, match="--out"):
        join_under(tmp_path / "out", name)


def test_join_under_keeps_names_inside(tmp_path):
    assert join_under(tmp_path, "sub/fig.png") == tmp_path / "sub" / "fig.png"


def test_output_folder_writes_only_inside_and_replaces_only_its_own(tmp_path):
    out = tmp_path / "out"
    with output_folder(out):
        atomic_write_text(out / "a.json", "1")
        with pytest.raises(ParameterError, match="outside --out"):
            atomic_write_text(tmp_path / "escaped.json", "x")
    assert not (tmp_path / "escaped.json").exists()
    assert json.loads((out / MANIFEST_NAME).read_text())["files"] == ["a.json"]
    with pytest.raises(ParameterError, match="a.json exists; pass --overwrite"):
        with output_folder(out, names=["a.json"]):
            pass
    (out / "notes.txt").write_text("someone else's")
    with output_folder(out, overwrite=True):
        atomic_write_text(out / "a.json", "2")                  # forcekit's own: replaced
        with pytest.raises(ParameterError, match="forcekit did not write it"):
            atomic_write_text(out / "notes.txt", "x")
    assert (out / "a.json").read_text() == "2" and (out / "notes.txt").read_text() == "someone else's"


def test_output_folder_appears_with_its_first_file(tmp_path):
    out = tmp_path / "new" / "out"
    with pytest.raises(RuntimeError):
        with output_folder(out, names=["a.json"]):
            raise RuntimeError("bad input before any write")
    assert not out.exists() and not out.parent.exists()
