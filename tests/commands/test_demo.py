"""`patriot demo --no-board` end to end at a small scale: render, track, table, report, reuse."""

from __future__ import annotations

import json

import pytest
import torch

from patriot.cli import main
from tests.egl import skip_without_egl


def test_demo_renders_tracks_and_reports(tmp_path, capsys):
    skip_without_egl()
    work = tmp_path / "demo"
    argv = ["demo", "--no-board", "--scale", "0.1", "--workdir", str(work), "--pipelines", "oracle"]
    assert main(argv) == 0
    out = capsys.readouterr().out
    assert "AC101" in out and "AC102" in out and "% in spec" in out
    metrics = json.loads((work / "report" / "metrics.json").read_text())
    assert "oracle σ=0.5px [deck]" in metrics["pipelines"]
    assert metrics["tracking"]["oracle σ=0.5px [deck]"]["id_switches"] == 0
    sheets = sorted((work / "overlays").glob("sheet_*.png"))
    assert len(sheets) == 6 and len(list((work / "overlays").glob("0*_pano_1.png"))) == 6
    lines = (work / "poses.jsonl").read_text().splitlines()
    assert len(lines) == len((work / "render" / "truth.jsonl").read_text().splitlines())
    # a second run reuses the identical render; --threads sets torch's CPU threads
    before = torch.get_num_threads()
    try:
        assert main([*argv, "--threads", "2"]) == 0
        assert torch.get_num_threads() == 2
    finally:
        torch.set_num_threads(before)
    assert "reusing the render" in capsys.readouterr().out


def test_demo_rejects_a_bad_scale_or_pipeline(tmp_path, capsys):
    assert main(["demo", "--no-board", "--scale", "7", "--workdir", str(tmp_path)]) == 2
    assert "--scale 7" in capsys.readouterr().err
    assert main(["demo", "--no-board", "--workdir", str(tmp_path), "--pipelines", "nope"]) == 2
    assert "unknown pipeline 'nope'" in capsys.readouterr().err
    with pytest.raises(SystemExit):  # argparse's one-line usage error
        main(["demo", "--no-board", "--workdir", str(tmp_path), "--threads", "0"])
    assert "--threads: must be at least 1" in capsys.readouterr().err


def _free_port() -> int:
    import socket

    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def test_demo_live_feeds_the_board_from_the_render_played_as_streams(tmp_path, capsys):
    from patriot.board.store import EventStore

    work = tmp_path / "demo"
    argv = ["demo", "--live", "--scale", "0.1", "--workdir", str(work), "--pipelines", "oracle"]
    assert main([*argv, "--max-seconds", "8", "--port", str(_free_port())]) == 0
    records = [json.loads(line) for line in (work / "live-poses.jsonl").read_text().splitlines()]
    steps = [r for r in records if r["capture_t"] is not None]
    assert steps and {c["name"] for c in steps[-1]["cameras"]} == {
        "pano_1", "pano_2", "pano_3", "pano_4", "pano_5", "fixed_fwd", "fixed_aft",
    }  # fmt: skip
    summary = json.loads((work / "live-poses.summary.json").read_text())
    assert summary["reason"] == "max-seconds" and summary["board_failures"] == 0
    # every record reached the board's event log, with its capture time
    store = EventStore(work / "board-live.sqlite3")
    try:
        payloads = [event.payload for event in store.events() if event.kind == "poses"]
    finally:
        store.close()
    assert len(payloads) == len(records)
    assert [p.get("capture_t") for p in payloads] == [r["capture_t"] for r in records]
