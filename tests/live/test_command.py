"""`patriot live` end to end on a rendered clip played as live: the poses file, the summary, a clean
stop on SIGTERM, and one-line errors before anything runs."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from patriot.cli import main
from patriot.data.rendered import RenderedDataset
from patriot.evaluation.experiment import aircraft_truth
from patriot.evaluation.pose_metrics import evaluate_poses
from patriot.records import PosesRecord
from tests.live.conftest import terminate

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def clip(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("live") / "clip"
    argv = [sys.executable, "-m", "patriot", "render", "two-aircraft-occlusion", "--out", str(out)]
    argv += ["--scale", "0.25", "--max-frames", "12", "--cameras", "pano_2", "pano_3", "--quiet"]
    subprocess.run(argv, check=True)
    return out


def _records(path: Path) -> list[dict]:
    return [json.loads(line) for line in path.read_text().splitlines()]


def test_live_oracle_on_a_played_clip_writes_every_step_against_the_truth(clip, tmp_path, capsys):
    out = tmp_path / "poses.jsonl"
    assert main(["live", str(clip), "--realtime", "--pipeline", "oracle", "--out", str(out)]) == 0
    records = _records(out)
    assert not out.with_name(out.name + ".partial").exists()
    steps = [r for r in records if r["capture_t"] is not None]
    assert steps and all(r["latency_s"] >= 0 and len(r["cameras"]) == 2 for r in steps)
    frames = [r["frame"] for r in steps]
    assert frames == sorted(frames) and len(set(frames)) == len(frames) and set(frames) <= set(range(12))
    summary = json.loads(out.with_suffix(".summary.json").read_text())
    assert summary["reason"] == "sources ended" and summary["steps"] == len(steps)
    # against the renderer's truth, beside the offline run of the same clip (`patriot track`)
    offline_out = tmp_path / "offline.jsonl"
    assert main(["track", str(clip), "--pipeline", "oracle", "--out", str(offline_out)]) == 0
    # (scored on the frames the live run processed: on a busy machine it may drop some)
    truth = [r for r in aircraft_truth(RenderedDataset(clip)) if r.frame in frames]
    live = evaluate_poses(truth, [PosesRecord.from_json(r) for r in steps]).overall
    offline_records = [PosesRecord.from_json(r) for r in _records(offline_out)]
    offline = evaluate_poses(truth, [r for r in offline_records if r.frame in frames]).overall
    assert live.matched_frames == offline.matched_frames > 0
    assert live.false_positives_per_frame == 0
    # the live tracker runs on wall-clock times, not the clip's, so its filtered poses differ a
    # little from the offline ones: one asset-frame either way
    assert abs(live.in_spec_frames - offline.in_spec_frames) <= 1


def test_sigterm_ends_a_looping_run_with_the_poses_file_complete(clip, tmp_path):
    out = tmp_path / "poses.jsonl"
    argv = [
        sys.executable,
        "-m",
        "patriot",
        "live",
        str(clip),
        "--realtime",
        "--loop",
        "--pipeline",
        "oracle",
    ]
    process = subprocess.Popen([*argv, "--out", str(out)], stderr=subprocess.PIPE, text=True)
    partial = out.with_name(out.name + ".partial")
    deadline = time.time() + 120
    while time.time() < deadline and not (partial.exists() and partial.stat().st_size > 0):
        time.sleep(0.2)
    assert partial.exists(), "no record written within 120 s"
    time.sleep(1.0)
    stderr = terminate(process)
    assert process.returncode == 0, stderr
    records = _records(out)  # every line whole JSON
    assert records and not partial.exists()
    assert json.loads(out.with_suffix(".summary.json").read_text())["reason"] == "stopped"


def test_bad_input_is_one_line_before_anything_runs(clip, tmp_path, capsys):
    def error(argv: list[str]) -> str:
        assert main(argv) == 2
        lines = capsys.readouterr().err.strip().splitlines()
        assert len(lines) == 1, lines
        return lines[0]

    out = str(tmp_path / "p.jsonl")
    assert "no such" in error(["live", str(tmp_path / "nothing"), "--out", out])
    assert "is a directory" in error(["live", str(clip), "--pipeline", "oracle", "--out", str(tmp_path)])
    sources = tmp_path / "s.json"
    sources.write_text(json.dumps({"sources": {"pano_2": str(clip / "none.mp4")}}))
    message = error(
        ["live", str(sources), "--cameras", str(clip / "cameras.json"), "--pipeline", "hrnet", "--out", out]
    )
    assert "pano_3" in message or "none.mp4" in message
    assert "oracle" in error(
        ["live", str(sources), "--cameras", str(clip / "cameras.json"), "--pipeline", "oracle", "--out", out]
    )
    missing = str(tmp_path / "missing.pt")
    assert "--checkpoint" in error(
        ["live", str(clip), "--pipeline", "pifpaf", "--checkpoint", missing, "--out", out]
    )
    assert "no network" in error(
        ["live", str(clip), "--pipeline", "oracle", "--checkpoint", missing, "--out", out]
    )
    assert not os.path.exists(out)


@pytest.mark.parametrize("flags", [[], ["--no-flip-test", "--detector-cameras", "0", "--no-people-detector"]])
def test_the_live_pipeline_takes_the_live_settings(flags, tmp_path):
    """hrnet with the shipped weights: no shared detections, the detector rotation, one keypoint
    pass on the tracks' crops, the flip test unless --no-flip-test, and the shipped people
    detector unless --no-people-detector."""
    import argparse

    from patriot.commands import live

    parser = argparse.ArgumentParser()
    live.add_arguments(parser)
    args = parser.parse_args(
        [str(tmp_path), "--pipeline", "hrnet", "--out", str(tmp_path / "p.jsonl"), *flags]
    )
    pipeline = live.live_pipeline(args)
    assert pipeline.detector.share is False and pipeline.refine_track_crops is False
    assert pipeline.rotation.per_step == (
        None if "--detector-cameras" in flags else live.DEFAULT_DETECTOR_CAMERAS
    )
    assert (pipeline.flip_permutation is None) is ("--no-flip-test" in flags)
    assert (pipeline.detector.people is None) is ("--no-people-detector" in flags)


def test_a_checkpoint_reaches_the_live_pipeline(tmp_path, monkeypatch):
    """--checkpoint: the pipeline's network from that file (the registry's builder gets it)."""
    import argparse

    from patriot.commands import live
    from patriot.pipelines import registry

    built = {}

    def fake_build(name, **options):
        built.update(name=name, **options)
        return "pipeline"

    monkeypatch.setattr(registry, "build_pipeline", fake_build)
    parser = argparse.ArgumentParser()
    live.add_arguments(parser)
    weights = tmp_path / "pifpaf_shufflenet.pt"
    args = parser.parse_args(
        [
            str(tmp_path),
            "--pipeline",
            "pifpaf",
            "--checkpoint",
            str(weights),
            "--out",
            str(tmp_path / "p.jsonl"),
        ]
    )
    assert live.live_pipeline(args) == "pipeline"
    assert built["name"] == "pifpaf" and built["checkpoint"] == weights
