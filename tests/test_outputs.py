"""patriot.outputs: an existing directory is replaced only when PATRIOT wrote it, or when forced."""

from __future__ import annotations

import os

import pytest

from patriot.errors import PatriotError
from patriot.outputs import (
    MARKER,
    check_output_file,
    is_patriot_output,
    output_directory,
    prepare_output_dir,
)


def test_a_new_or_empty_directory_is_built_and_marked(tmp_path):
    (tmp_path / "empty").mkdir()
    for name in ("new", "empty"):
        with output_directory(prepare_output_dir(tmp_path / name, "render")) as work:
            (work / "a.txt").write_text("one")
        assert sorted(os.listdir(tmp_path / name)) == sorted([MARKER, "a.txt"])
        assert is_patriot_output(tmp_path / name)
    assert sorted(os.listdir(tmp_path)) == ["empty", "new"]  # no temporary siblings left


def test_a_foreign_directory_is_refused_unless_forced(tmp_path):
    home = tmp_path / "home"
    (home / ".ssh").mkdir(parents=True)
    (home / ".ssh" / "id_ed25519").write_text("key")
    with pytest.raises(PatriotError, match=r"not a PATRIOT output.*--force") as info:
        prepare_output_dir(home, "render")
    assert "\n" not in str(info.value)
    assert (home / ".ssh" / "id_ed25519").read_text() == "key"
    with output_directory(prepare_output_dir(home, "render", force=True)) as work:
        (work / "a.txt").write_text("one")
    assert sorted(os.listdir(home)) == sorted([MARKER, "a.txt"])


def test_a_patriot_output_is_replaced_and_a_crash_keeps_it(tmp_path):
    target = tmp_path / "out"
    with output_directory(prepare_output_dir(target, "render")) as work:
        (work / "a.txt").write_text("one")
    with pytest.raises(RuntimeError), output_directory(prepare_output_dir(target, "render")) as work:
        (work / "b.txt").write_text("two")
        raise RuntimeError("crash")
    assert sorted(os.listdir(target)) == sorted([MARKER, "a.txt"])
    with output_directory(prepare_output_dir(target, "show")) as work:
        (work / "c.txt").write_text("three")
    assert sorted(os.listdir(target)) == sorted([MARKER, "c.txt"])
    assert sorted(os.listdir(tmp_path)) == ["out"]


def test_the_check_is_made_again_before_replacing(tmp_path):
    target = tmp_path / "out"
    target.mkdir()
    prepared = prepare_output_dir(target, "render")  # empty: fine
    with pytest.raises(PatriotError, match="not a PATRIOT output"), output_directory(prepared) as work:
        (target / "notes.txt").write_text("written meanwhile")
        (work / "a.txt").write_text("one")
    assert os.listdir(target) == ["notes.txt"]
    assert sorted(os.listdir(tmp_path)) == ["out"]


def test_the_current_directory_home_inputs_and_files_are_refused(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    for path in (".", tmp_path, tmp_path.parent):
        with pytest.raises(PatriotError, match="current directory"):
            prepare_output_dir(path, "render")
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    (tmp_path / "home").mkdir()
    with pytest.raises(PatriotError, match="refusing"):
        prepare_output_dir("~", "render", force=True)
    (tmp_path / "data").mkdir()
    with pytest.raises(PatriotError, match="is the input"):
        prepare_output_dir("data", "show", inputs=["data"], force=True)
    with pytest.raises(PatriotError, match="contains the input"):
        prepare_output_dir("data", "show", inputs=["data/annotations.json"], force=True)
    (tmp_path / "file").write_text("x")
    with pytest.raises(PatriotError, match="not a directory"):
        prepare_output_dir("file", "render", force=True)
    with pytest.raises(PatriotError, match="is a directory"):
        check_output_file("data")
    with pytest.raises(PatriotError, match="is the input"):
        check_output_file("file", inputs=[tmp_path / "file"])
    with pytest.raises(PatriotError, match="not a directory"):
        check_output_file("file/poses.jsonl")
    assert check_output_file("new/poses.jsonl").name == "poses.jsonl"  # its parent can be made


@pytest.mark.skipif(os.geteuid() == 0, reason="root may write anywhere")
def test_an_unwritable_parent_is_refused(tmp_path):
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    try:
        with pytest.raises(PatriotError, match="no permission"):
            prepare_output_dir(locked / "out", "render")
        with pytest.raises(PatriotError, match="no permission"):
            check_output_file(locked / "poses.jsonl")
    finally:
        locked.chmod(0o700)


def test_a_linked_output_is_replaced_where_it_really_is(tmp_path):
    real = tmp_path / "real"
    with output_directory(prepare_output_dir(real, "render")) as work:
        (work / "a.txt").write_text("one")
    (tmp_path / "link").symlink_to(real)
    with output_directory(prepare_output_dir(tmp_path / "link", "render")) as work:
        (work / "b.txt").write_text("two")
    assert (tmp_path / "link").is_symlink() and sorted(os.listdir(real)) == sorted([MARKER, "b.txt"])
    assert sorted(os.listdir(tmp_path)) == ["link", "real"]
