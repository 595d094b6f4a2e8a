"""Write access: refused writes are logged and audited; tokens from a file or the environment."""

from __future__ import annotations

import logging
import os

import httpx
import pytest

from patriot.board.tokens import read_token_file, resolve_token
from patriot.cli import main
from patriot.errors import PatriotError
from tests.board.conftest import AUTH, BoardProcess, pose, record


def test_refused_writes_go_to_the_log_and_the_audit_table(client, service, caplog):
    caplog.set_level(logging.WARNING, logger="patriot.board")
    body = record(0, 0.0, pose("T1", 100, 0))
    assert client.post("/api/poses", json=body).status_code == 401
    assert (
        client.post(
            "/api/runs", json={"started_wall": 1.7e9}, headers={"Authorization": "Bearer x"}
        ).status_code
        == 403
    )
    assert client.post("/api/poses", json=body, headers=AUTH).status_code == 200  # accepted: not audited
    audit = service.store.rejected_writes()
    assert [(a.status, a.route, a.client, a.detail) for a in audit] == [
        (401, "POST /api/poses", "testclient:50000", "no bearer token"),
        (403, "POST /api/runs", "testclient:50000", "wrong token"),
    ]
    lines = [r.getMessage() for r in caplog.records if r.name == "patriot.board"]
    assert lines == [
        "write refused: HTTP 401 POST /api/poses from testclient:50000 (no bearer token)",
        "write refused: HTTP 403 POST /api/runs from testclient:50000 (wrong token)",
    ]
    assert all(
        r.created == pytest.approx(a.wall, abs=1.0) for r, a in zip(caplog.records, audit, strict=True)
    )


def _token_file(tmp_path, text: str, mode: int = 0o600):
    path = tmp_path / "token"
    path.write_text(text)
    path.chmod(mode)
    return path


def test_token_files_first_line_and_their_errors(tmp_path, monkeypatch):
    assert read_token_file(_token_file(tmp_path, "  s3cret-1 \nignored\n"), "--token-file") == "s3cret-1"
    with pytest.raises(PatriotError, match=r"--token-file .*token: its first line is empty"):
        read_token_file(_token_file(tmp_path, "\nsecret\n"), "--token-file")
    with pytest.raises(PatriotError, match=r"readable by every user; chmod 600"):
        read_token_file(_token_file(tmp_path, "s3cret\n", 0o644), "--token-file")
    with pytest.raises(PatriotError, match=r"--board-token-file .*nope: no such file"):
        read_token_file(tmp_path / "nope", "--board-token-file")
    monkeypatch.setenv("PATRIOT_BOARD_TOKEN", "from-env")
    assert resolve_token(None, None, "--token-file") == "from-env"
    assert resolve_token(None, _token_file(tmp_path, "from-file\n"), "--token-file") == "from-file"
    with pytest.raises(PatriotError, match="not both"):
        resolve_token("x", tmp_path / "token", "--token-file")


def test_the_board_reads_its_token_from_a_file_and_logs_refusals_on_stderr(tmp_path):
    token = _token_file(tmp_path, "file-token-77\n")
    board = BoardProcess(tmp_path / "b.sqlite3", "--token-file", str(token), token=None)
    try:
        assert "file-token-77" not in board.read_line(timeout_s=0.3)
        body = record(0, 0.0, pose("T1", 100, 0))
        good = httpx.post(
            f"{board.url}/api/poses", json=body, headers={"Authorization": "Bearer file-token-77"}
        )
        bad = httpx.post(f"{board.url}/api/poses", json=body, headers={"Authorization": "Bearer guess"})
        assert (good.status_code, bad.status_code) == (200, 403)
    finally:
        board.kill()
    err = board.stderr_text
    assert "write refused: HTTP 403 POST /api/poses from 127.0.0.1:" in err and "(wrong token)" in err


@pytest.mark.parametrize("verb", ["board", "track", "live"])
def test_a_bad_token_file_is_one_line_before_any_work(verb, tmp_path, capsys, monkeypatch):
    monkeypatch.delenv("PATRIOT_BOARD_TOKEN", raising=False)
    missing = tmp_path / "missing-token"
    source = tmp_path / "render"
    source.mkdir()
    argv = {
        "board": ["board", "--db", str(tmp_path / "b.sqlite3"), "--token-file", str(missing)],
        "track": ["track", str(source), "--out", str(tmp_path / "p.jsonl"), "--board", "http://127.0.0.1:9"],
        "live": ["live", str(source), "--out", str(tmp_path / "p.jsonl"), "--board", "http://127.0.0.1:9"],
    }[verb]
    if verb != "board":
        argv += ["--board-token-file", str(missing)]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    flag = "--token-file" if verb == "board" else "--board-token-file"
    assert err == [f"patriot {verb}: error: {flag} {missing}: no such file"]
    assert not os.path.exists(tmp_path / "p.jsonl") and not os.path.exists(tmp_path / "b.sqlite3")


def test_feeding_verbs_without_any_token_say_where_to_put_one(tmp_path, capsys, monkeypatch):
    monkeypatch.delenv("PATRIOT_BOARD_TOKEN", raising=False)
    source = tmp_path / "render"
    source.mkdir()
    assert (
        main(["live", str(source), "--out", str(tmp_path / "p.jsonl"), "--board", "http://127.0.0.1:9"]) == 2
    )
    err = capsys.readouterr().err.strip()
    assert (
        err == "patriot live: error: --board needs --board-token, --board-token-file or $PATRIOT_BOARD_TOKEN"
    )
