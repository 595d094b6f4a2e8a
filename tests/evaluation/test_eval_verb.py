"""``patriot eval DIR`` (one dataset) reports the aircraft type confusion beside the pose table."""

from __future__ import annotations

import json

from patriot.cli import main
from tests.label_dataset import write_label_dataset


def test_the_dataset_report_has_the_type_confusion(tmp_path, rig):
    frames = 6
    dataset = write_label_dataset(
        tmp_path / "ds",
        rig,
        {"AC1": lambda t: (100.0 + 3.0 * t, -5.0, 0.0), "AC2": lambda t: (260.0, 10.0, 170.0)},
        frames=frames,
    )
    out = tmp_path / "report"
    args = ["eval", str(dataset), "--pipelines", "oracle", "--solvers", "deck", "--oracle-noise", "0.5"]
    assert main([*args, "--out", str(out)]) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    confusion = metrics["type_confusion"]["oracle σ=0.5px [deck]"]
    # the oracle reads the labels: both F/A-18s found as F/A-18s at every step, nothing else
    assert confusion["counts"]["fa18"] == {"e2": 0, "fa18": 2 * frames, "mh60": 0}
    assert sum(confusion["missed"].values()) == 0 and sum(confusion["false_aircraft"].values()) == 0
    report = (out / "report.md").read_text()
    assert "## Aircraft type confusion" in report
    assert f"| fa18 | 0 | {2 * frames} | 0 | 0 |" in report
