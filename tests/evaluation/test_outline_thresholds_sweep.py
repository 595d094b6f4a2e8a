"""benchmarks/outline_thresholds.py chooses outline thresholds on the validation suite: it refuses
the evaluation suite unless a run reports the chosen settings, and its candidates are
OutlineConfig fields with values of the field's type."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def sweep_script():
    path = ROOT / "benchmarks" / "outline_thresholds.py"
    spec = importlib.util.spec_from_file_location("outline_thresholds", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def run_main(script, monkeypatch, *args: str) -> str:
    """The one-line exit message of ``main`` with ``args`` (each case exits before any work)."""
    monkeypatch.setattr(sys, "argv", ["outline_thresholds.py", *args])
    with pytest.raises(SystemExit) as stop:
        script.main()
    return str(stop.value)


def test_the_evaluation_suite_is_refused_unless_the_run_reports_the_chosen_settings(monkeypatch, tmp_path):
    script = sweep_script()
    message = run_main(script, monkeypatch, "--suite", "evaluation", "--cache", str(tmp_path))
    assert "thresholds are chosen on validation" in message
    message = run_main(
        script,
        monkeypatch,
        *("--suite", "evaluation", "--cache", str(tmp_path), "--final-report", "--set", "min_points=40"),
    )
    assert "drop --set" in message
    assert not any(tmp_path.iterdir())  # refused before anything was rendered or run


def test_candidates_are_one_per_value_in_the_fields_type():
    script = sweep_script()
    assert script.parse_candidates(["min_supported_inliers=210,525", "max_median_residual_px=0.5,none"]) == [
        ("min_supported_inliers", 210),
        ("min_supported_inliers", 525),
        ("max_median_residual_px", 0.5),
        ("max_median_residual_px", None),
    ]
    assert isinstance(script.parse_candidates(["min_supported_inliers=210"])[0][1], int)
    assert isinstance(script.parse_candidates(["prior_agreement_m=1"])[0][1], float)


@pytest.mark.parametrize("item", ["no_such_field=1", "retry_turns_deg=4", "min_points=", "min_points=many"])
def test_a_candidate_that_is_not_a_scalar_field_value_is_refused(item):
    with pytest.raises(SystemExit, match="--set"):
        sweep_script().parse_candidates([item])


def test_the_oracle_or_an_unknown_pipeline_is_refused_before_any_work(monkeypatch, tmp_path):
    script = sweep_script()
    for name in ("oracle", "no-such-pipeline"):
        message = run_main(script, monkeypatch, "--pipeline", name, "--cache", str(tmp_path))
        assert f"--pipeline {name!r}: not an image pipeline" in message
    assert not any(tmp_path.iterdir())


def test_no_baseline_without_candidates_is_refused_before_any_work(monkeypatch, tmp_path):
    message = run_main(sweep_script(), monkeypatch, "--cache", str(tmp_path), "--no-baseline")
    assert "--no-baseline runs the --set candidates only" in message
    assert not any(tmp_path.iterdir())
