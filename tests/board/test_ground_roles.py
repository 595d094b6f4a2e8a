"""A person's role (SPEC 3) goes through the board: posted, kept, in /api/state and in history."""

from __future__ import annotations

from tests.board.conftest import AUTH, pose, record


def _assets(client, path: str = "/api/state") -> dict[str, dict]:
    return {a["id"]: a for a in client.get(path).json()["assets"]}


def test_role_is_kept_and_reported(client):
    first = record(
        0, 0.0, pose("T1", 250.0, 4.0, None, "person", role="yellow"), pose("T2", 230.0, 0.0, None, "tractor")
    )
    assert client.post("/api/poses", json=first, headers=AUTH).status_code == 200
    second = record(1, 0.2, pose("T1", 250.2, 4.0, None, "person", role="unknown"))
    assert client.post("/api/poses", json=second, headers=AUTH).status_code == 200
    now = _assets(client)
    assert now["T1"]["role"] == "unknown" and now["T1"]["yaw_deg"] is None
    then = _assets(client, "/api/history?t=0.1")
    assert then["T1"]["role"] == "yellow" and then["T2"]["role"] is None


def test_a_malformed_role_is_refused(client):
    bad = record(0, 0.0, pose("T1", 250.0, 4.0, None, "person", role="Yellow<script>"))
    assert client.post("/api/poses", json=bad, headers=AUTH).status_code == 422
