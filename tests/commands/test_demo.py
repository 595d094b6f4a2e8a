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
