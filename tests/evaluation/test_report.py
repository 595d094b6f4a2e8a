"""The report folder: report.md rows, metrics.json, valid PNG plots, atomic writing."""

from __future__ import annotations

import json
import math

import cv2
import numpy as np
import pytest

from patriot.evaluation import FrameTiming, evaluate_poses
from patriot.evaluation import report as report_module
from patriot.evaluation.plots import unobservable_spans
from patriot.evaluation.report import format_table, write_report
from patriot.records import DeckPose, PosesRecord


def strict_json(text):
    def refuse(constant):
        raise ValueError(f"non-standard JSON constant {constant}")

    return json.loads(text, parse_constant=refuse)


def scenario(n_frames=40):
    return [
        PosesRecord(
            f,
            f / 10,
            None,
            [
                DeckPose("AC101", "fa18", 120 + f, -10, 90.0 - f),
                DeckPose("AC102", "fa18", 200 - f, 5, -90.0),
                DeckPose("P1", "person", 150, 0, 0.0),
            ],
        )
        for f in range(n_frames)
    ]


def noisy(truth, rng, metres, degrees, drop_every=0):
    out = []
    for record in truth:
        assets = []
        for k, pose in enumerate(record.assets):
            if drop_every and record.frame % drop_every == 0 and k == 0:
                continue
            yaw = None if pose.class_name == "person" else pose.yaw_deg + rng.normal(0, degrees)
            assets.append(DeckPose(f"e{k}", pose.class_name, pose.x + rng.normal(0, metres), pose.y, yaw))
        out.append(PosesRecord(record.frame, record.t, None, assets))
    return out


@pytest.fixture
def results(rng):
    truth = scenario()
    observable = {
        (r.frame, a.id): not (a.id == "AC101" and 10 <= r.frame < 18) for r in truth for a in r.assets
    }
    timings = [FrameTiming(r.frame, 0.05 + 0.01 * rng.random(), {"solver": 0.01}) for r in truth]
    return {
        "oracle": evaluate_poses(
            truth, noisy(truth, rng, 0.05, 0.05, 7), timings=timings, observable=observable
        ),
        "encdec": evaluate_poses(truth, noisy(truth, rng, 1.5, 10.0), observable=observable),
    }


def test_report_files_are_complete_and_parseable(tmp_path, results):
    out = tmp_path / "report"
    keypoint_errors = {
        "oracle": {
            "keypoints": {"nose": {"n": 40, "missed": 2, "median_px": 0.41, "p95_px": 0.93}},
            "all": {"n": 40, "missed": 2, "median_px": 0.41, "p95_px": 0.93},
        }
    }
    tracking = {"oracle": {"mota": np.float64(0.99), "idf1": 1.0, "num_switches": np.int64(0)}}
    write_report(
        out,
        results,
        scenario_name="two-aircraft",
        tracking=tracking,
        keypoint_errors=keypoint_errors,
        notes=["renderer: moderngl"],
    )

    metrics = strict_json((out / "metrics.json").read_text())
    assert metrics["scenario"] == "two-aircraft"
    for pipeline, result in results.items():
        for asset_id, row in result.assets.items():
            assert metrics["pipelines"][pipeline]["assets"][asset_id]["in_spec_pct"] == pytest.approx(
                row.in_spec_pct
            )
    assert metrics["tracking"]["oracle"]["num_switches"] == 0

    lines = (out / "report.md").read_text().splitlines()
    for pipeline, result in results.items():
        for asset_id, row in [*result.assets.items(), ("all", result.overall)]:
            cells = next(line for line in lines if line.startswith(f"| {pipeline} | {asset_id} |")).split(
                " | "
            )
            assert cells[4] == f"{row.in_spec_pct:.1f}"
            assert cells[6] == f"{row.distance_median_m:.3f}"
    assert "| oracle | AC101 | fa18 | 40 | 85.0 |" in "\n".join(lines)  # 6 of 40 frames dropped, rest in spec
    for paper_row in (
        "| OpenPifPaf | pifpaf | 94–95 | 0.4 | 0.3 | 69 |",
        "| HigherHRNet | higherhrnet | 87–94 | — | — | 729 |",
        "| Faster R-CNN + HRNet | hrnet | 83–90 | 0.9 | 0.7 | 170 |",
        "| Encoder-decoder + DLT | encdec | 12–18 | 3.2 | 11.0 | — |",
    ):
        assert paper_row in lines
    assert any("paper's own" in line and line.startswith("## ") for line in lines)
    assert "| oracle | 0.990 | 1.000 | 0 |" in lines
    assert "| nose | 0.41 | 0.93 | 2 |" in lines
    assert "- renderer: moderngl" in lines
    # Every Markdown table row has as many cells as its header.
    widths, previous = [], False
    for line in lines:
        if line.startswith("|"):
            if not previous:
                widths.append(set())
            widths[-1].add(len(line.strip("|").split("|")))
        previous = line.startswith("|")
    assert len(widths) == 5 and all(len(w) == 1 for w in widths)  # pose, paper, tracking, stages, keypoints

    assert sorted(metrics["plots"]) == [
        "plots/error_AC101.png",
        "plots/error_AC102.png",
        "plots/error_P1.png",
        "plots/yaw-hist_encdec.png",
        "plots/yaw-hist_oracle.png",
    ]
    for name in metrics["plots"]:
        image = cv2.imread(str(out / name))
        assert image is not None and image.shape[0] > 200 and image.shape[1] > 400
        assert f"]({name})" in "\n".join(lines)
    assert not [p for p in out.rglob("*") if p.name.endswith(".tmp")]


def test_a_crash_mid_write_leaves_no_partial_report(tmp_path, results, monkeypatch):
    monkeypatch.setattr(report_module, "write_plots", lambda *_args: [])  # plots are tested above
    out = tmp_path / "report"
    one = {"oracle": results["oracle"]}
    write_report(out, one, scenario_name="first")
    before = (out / "report.md").read_text()

    def crash(*_args, **_kwargs):
        raise RuntimeError("disk on fire")

    monkeypatch.setattr(report_module, "keypoint_table", crash)  # fails after the pose tables are written
    with pytest.raises(RuntimeError):
        write_report(out, one, scenario_name="second", keypoint_errors={"oracle": {}})
    assert (out / "report.md").read_text() == before
    with pytest.raises(RuntimeError):
        write_report(tmp_path / "fresh", one, scenario_name="second", keypoint_errors={"oracle": {}})
    assert not (tmp_path / "fresh" / "report.md").exists()
    assert not [p for p in tmp_path.rglob("*") if p.name.endswith(".tmp")]


def test_format_table_is_aligned_plain_text(results):
    text = format_table(results)
    lines = text.splitlines()
    assert len({len(line) for line in lines}) == 1  # every column padded to one width
    assert lines[0].split()[:2] == ["Pipeline", "Asset"]
    row = results["encdec"].assets["AC102"]
    cells = next(line for line in lines if line.startswith("encdec") and " AC102 " in line).split()
    assert cells[4] == f"{row.in_spec_pct:.1f}" and cells[-1] == f"{row.false_positives_per_frame:.2f}"
    assert sum(line.startswith("oracle ") for line in lines) == 4  # three assets and the pooled row


def test_unobservable_spans_cover_each_hidden_run():
    t = np.arange(10) * 0.1
    hidden = np.zeros(10, dtype=bool)
    hidden[[0, 4, 5, 6]] = True
    spans = unobservable_spans(t, ~hidden)
    assert [(round(a, 6), round(b, 6)) for a, b in spans] == [(-0.05, 0.05), (0.35, 0.65)]
    assert unobservable_spans(t, np.ones(10, dtype=bool)) == []
    assert all(math.isfinite(x) for span in spans for x in span)
