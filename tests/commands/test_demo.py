"""`patriot demo` end to end at a small scale: render, track into the board, table, report, reuse."""

from __future__ import annotations

import json
import os
import select
import subprocess
import sys
import time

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
    # the people and the tractor of the scenario: a row each below the aircraft's table
    rows = {tuple(line.split()[:4]): line.split() for line in out.splitlines()}
    people, tractor = (rows.get(("oracle", "σ=0.5px", "[deck]", name)) for name in ("person", "tractor"))
    assert "% within spec (seen)" in out and people is not None and tractor is not None
    assert people[4] == "3" and tractor[4] == "1"  # assets of the class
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


def test_the_default_table_is_the_default_pipeline_and_the_oracle_every_pipeline_one_flag_away():
    from patriot.commands.demo import table_variants

    shipped = ["oracle", "hrnet", "encdec", "pifpaf", "higherhrnet"]
    rows, followed = table_variants(shipped, everything=False)
    assert [row.label for row in rows] == ["hrnet [deck+outline]", "oracle σ=0.5px [deck]"]
    assert followed is rows[0]
    rows, followed = table_variants(shipped, everything=True)
    labels = [row.label for row in rows]
    assert (
        followed.label == "hrnet [deck+outline]" and len(labels) == 4 + 4
    )  # the oracle's 2 solvers × 2 noises
    assert {
        "encdec [deck+outline]",
        "pifpaf [deck+outline]",
        "higherhrnet [deck+outline]",
        "oracle σ=1px [pnp-svd]",
    } <= set(labels)
    rows, followed = table_variants(["oracle"], everything=False)  # no network weights
    assert [row.label for row in rows] == ["oracle σ=0.5px [deck]"] and followed is rows[0]


def test_the_board_follows_the_tracking_as_it_goes_then_replays_it(tmp_path):
    """The demo with its board: the tracked poses reach a real board process while the render is
    tracked (one run, every time step), then the board replays them."""
    from patriot.board.store import EventStore

    skip_without_egl()
    work = tmp_path / "demo"
    argv = [sys.executable, "-m", "patriot", "demo", "--scale", "0.1", "--workdir", str(work)]
    argv += ["--pipelines", "oracle", "--port", str(_free_port())]
    demo = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=os.environ)
    lines: list[str] = []
    try:
        deadline = time.monotonic() + 600
        while not any("replays the tracked poses" in line for line in lines):
            assert time.monotonic() < deadline and demo.poll() is None, "".join(lines[-30:])
            if select.select([demo.stdout], [], [], 1.0)[0]:
                lines.append(demo.stdout.readline())
    finally:
        demo.terminate()
        demo.wait(timeout=30)
    out = "".join(lines)
    followed = next(line for line in lines if line.startswith("demo: the board at"))
    assert "oracle σ=0.5px [deck]" in followed and "% in spec" in out
    time_steps = len((work / "render" / "truth.jsonl").read_text().splitlines())
    store = EventStore(work / "board.sqlite3")
    try:
        (run,) = [run for run in store.runs() if run.source == "patriot demo"]
        posted = [event.payload for event in store.events(run.key) if event.kind == "poses"]
    finally:
        store.close()
    assert [p["frame"] for p in posted] == list(range(time_steps))
    tracked = [json.loads(line) for line in (work / "poses.jsonl").read_text().splitlines()]
    assert [len(p["assets"]) for p in posted] == [len(r["assets"]) for r in tracked]
