"""`patriot board` as a user runs it: tokens, one-line errors, --replay."""

from __future__ import annotations

import json
import socket
import time

import httpx

from patriot.cli import main
from tests.board.conftest import BoardProcess, pose, record


def _post(url: str, token: str) -> int:
    body = record(0, 0.0, pose("T1", 100, 0))
    return httpx.post(f"{url}/api/poses", json=body, headers={"Authorization": f"Bearer {token}"}).status_code


def test_without_a_token_one_is_made_and_printed_and_replay_feeds_the_board(tmp_path):
    """One process for two checks (each start costs seconds): the printed token, and --replay."""
    poses = tmp_path / "poses.jsonl"
    lines = [record(i, i * 0.1, pose("AC101", 100 + i, 5, 10)) for i in range(30)]
    poses.write_text("".join(json.dumps(line) + "\n" for line in lines))
    board = BoardProcess(tmp_path / "b.sqlite3", "--replay", str(poses), "--speed", "50", token=None)
    try:
        line = board.read_line()
        assert "operator token" in line
        token = line.rsplit(" ", 1)[-1].strip()
        assert len(token) >= 20
        replaying = board.read_line()
        assert "replaying" in replaying and "30 records" in replaying
        deadline = time.monotonic() + 20
        state = {}
        while time.monotonic() < deadline:
            state = httpx.get(f"{board.url}/api/state").json()
            if state["seq"] == 30:
                break
            time.sleep(0.05)
        assert state["seq"] == 30 and state["assets"][0]["x"] == 129.0
        assert _post(board.url, "guess") == 403
        assert _post(board.url, token) == 200
    finally:
        board.kill()


def test_token_from_the_environment_is_used_and_not_printed(tmp_path):
    board = BoardProcess(tmp_path / "b.sqlite3", token=None, env_token="from-env-123")
    try:
        assert "from-env-123" not in board.read_line(timeout_s=0.3)
        assert _post(board.url, "from-env-123") == 200
    finally:
        board.kill()


def test_bad_replay_file_is_one_line(tmp_path, capsys):
    poses = tmp_path / "poses.jsonl"
    poses.write_text('{"frame": 0, "t": 0, "assets": []}\n{"frame": 1, "t": 0.1}\n')
    assert main(["board", "--db", str(tmp_path / "b.sqlite3"), "--replay", str(poses)]) == 2
    err = capsys.readouterr().err.strip()
    assert err == f"patriot board: error: {poses}: line 2: assets: Field required"


def test_busy_port_is_one_line(tmp_path, capsys):
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen(1)
        port = busy.getsockname()[1]
        assert main(["board", "--db", str(tmp_path / "b.sqlite3"), "--port", str(port), "--token", "x"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"cannot listen on 127.0.0.1:{port}" in err[0]
