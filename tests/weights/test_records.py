"""The shipped weights' records: they match the files on disk and the checkpoints' own metadata,
and a shipped file that is not its record's is refused when loaded."""

from __future__ import annotations

import hashlib
import math
import shutil

import pytest

from patriot.errors import PatriotError
from patriot.models.checkpoint import load_checkpoint, save_checkpoint
from patriot.weights import records
from patriot.weights.records import SHIPPED_DIR, SHIPPED_WEIGHTS, check_shipped_weights, file_sha256


def test_every_shipped_file_has_its_record_and_every_record_its_file():
    assert {path.name for path in SHIPPED_DIR.glob("*.pt")} == set(SHIPPED_WEIGHTS)
    for name, record in SHIPPED_WEIGHTS.items():
        with open(SHIPPED_DIR / name, "rb") as handle:
            assert hashlib.file_digest(handle, "sha256").hexdigest() == record.sha256, name
        assert (SHIPPED_DIR / record.log).is_file()


@pytest.mark.parametrize("name", sorted(SHIPPED_WEIGHTS))
def test_a_record_says_what_its_checkpoint_says(name):
    record = SHIPPED_WEIGHTS[name]
    saved = load_checkpoint(SHIPPED_DIR / name, record.model)
    assert saved.command == record.command
    for metric, value in record.validation.items():
        # the record keeps three significant figures: within half a unit of the third
        assert math.isclose(value, saved.metrics[metric], rel_tol=5e-3), metric


@pytest.fixture
def shipped(tmp_path, monkeypatch):
    """A stand-in for the shipped directory holding a copy of the (smallest) shipped encdec.pt."""
    shipped = tmp_path / "shipped"
    shipped.mkdir()
    shutil.copy(SHIPPED_DIR / "encdec.pt", shipped / "encdec.pt")
    monkeypatch.setattr(records, "SHIPPED_DIR", shipped)
    return shipped


def test_a_shipped_file_changed_without_its_record_is_refused(shipped, tmp_path):
    saved = load_checkpoint(shipped / "encdec.pt", "encdec")  # the recorded bytes load
    saved.command = "another run"
    save_checkpoint(shipped / "encdec.pt", saved, half=True)
    with pytest.raises(
        PatriotError, match=r"encdec\.pt: its sha256 is not the one in patriot/weights/records"
    ):
        load_checkpoint(shipped / "encdec.pt", "encdec")
    # the same bytes anywhere else ($PATRIOT_WEIGHTS, --checkpoint) have no record and load
    elsewhere = tmp_path / "encdec.pt"
    shutil.copy(shipped / "encdec.pt", elsewhere)
    assert load_checkpoint(elsewhere, "encdec").command == "another run"


def test_a_shipped_file_with_no_record_is_refused(shipped):
    shutil.copy(shipped / "encdec.pt", shipped / "encdec-new.pt")
    with pytest.raises(PatriotError, match=r"encdec-new\.pt: a shipped weights file with no record"):
        check_shipped_weights(shipped / "encdec-new.pt")


def test_a_file_is_hashed_once_until_it_changes(tmp_path, monkeypatch):
    made, sha256 = [], hashlib.sha256

    def counting_sha256():
        made.append(1)
        return sha256()

    monkeypatch.setattr(records.hashlib, "sha256", counting_sha256)
    path = tmp_path / "weights.pt"
    path.write_bytes(b"first")
    first = file_sha256(path)
    assert file_sha256(path) == first and len(made) == 1
    path.write_bytes(b"second, longer")  # another size (and mtime): a new entry
    assert file_sha256(path) == hashlib.new("sha256", b"second, longer").hexdigest()
    assert len(made) == 2
