"""docs/results.md's tables are made from committed metrics and benchmark JSON
(scripts/results_table.py), never typed: the committed doc matches, a hand-edited table or a table
under a marker with no generator fails the check, and a table shows the numbers it is given."""

from __future__ import annotations

import importlib.util
import json
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def results_table_script():
    spec = importlib.util.spec_from_file_location("results_table", ROOT / "scripts" / "results_table.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # its dataclasses look their module up there
    spec.loader.exec_module(module)
    return module


def test_the_committed_suite_tables_match_the_committed_metrics():
    script = results_table_script()
    text = script.RESULTS_DOC.read_text(encoding="utf-8")
    assert script.rewrite_results_doc(text) == text, "run scripts/results_table.py"
    metrics = json.loads(script.SUITE_METRICS.read_text(encoding="utf-8"))
    assert metrics["suite"] == "evaluation"  # reported from the evaluation suite, never the validation one


def test_a_suite_table_shows_the_numbers_it_is_given(tmp_path):
    script = results_table_script()
    confusion = {"matched": 8, "correct": 6}
    summary = {
        "steps": 20,
        "aircraft_steps": 10,
        "in_spec_pct": 40.0,
        "distance_median_m": 0.1234,
        "distance_p95_m": 2.5,
        "angle_median_deg": 0.456,
        "angle_p95_deg": None,
        "false_aircraft_per_step": 0.25,
        "id_switches": 3,
        "type_confusion": confusion,
        "by_scenario": {"s1": 40.0},
        "by_kind": {"e2 folded": {"aircraft_steps": 10, "in_spec_pct": 40.0}},
    }
    metrics = {"pipelines": ["hrnet [deck+outline]"], "summary": {"hrnet [deck+outline]": summary},
               "scenarios": {"s1": {"covers": ["haze", "e2-folded"]}}}  # fmt: skip
    path = tmp_path / "metrics.json"
    path.write_text(json.dumps(metrics))
    doc = script.rewrite_results_doc("a\n<!-- suite:begin -->\nold\n<!-- suite:end -->\nb\n", path)
    lines = doc.splitlines()
    assert lines[0] == "a" and lines[-1] == "b" and "old" not in lines
    # 6 of 8 matched steps of the right type = 75 %; p95 yaw unknown
    assert (
        "| `hrnet [deck+outline]` | 20 | 10 | 40.0 % | 0.123 / 2.500 | 0.46 / — | 0.25 | 3 | 75.0 % |"
        in lines
    )
    assert "| `s1` | haze, e2-folded | 40.0 |" in lines
    assert "| e2 folded | 10 | 40.0 |" in lines


def test_the_live_table_shows_the_live_benchmarks_numbers():
    script = results_table_script()
    doc = script.rewrite_live_table("a\n<!-- live:begin -->\nold\n<!-- live:end -->\nb\n")
    lines = doc.splitlines()
    assert lines[0] == "a" and lines[-1] == "b" and "old" not in lines
    live = json.loads((script.RESULTS / "live.json").read_text())
    (row,) = [line for line in lines if "`benchmarks/results/live.json`" in line]
    assert f"| {live['processed_hz']:.2f} steps/s |" in row
    assert f"{live['glass_to_board_s']['p95']:.2f} s" in row


def _copies(tmp_path):
    """README.md and docs/results.md copied into ``tmp_path`` (the committed text)."""
    script = results_table_script()
    readme, doc = tmp_path / "README.md", tmp_path / "results.md"
    readme.write_text(script.README.read_text(encoding="utf-8"), encoding="utf-8")
    doc.write_text(script.RESULTS_DOC.read_text(encoding="utf-8"), encoding="utf-8")
    return script, readme, doc


def _check(script, readme, doc):
    return script.main(["--check", "--readme", str(readme), "--results-doc", str(doc)])


def test_every_generated_block_of_the_results_doc_matches_its_committed_files(tmp_path):
    script, readme, doc = _copies(tmp_path)
    assert _check(script, readme, doc) == 0, "run scripts/results_table.py"
    names = set(script.MARKER.findall(doc.read_text(encoding="utf-8")))
    assert names == {block.name for block in script.RESULTS_DOC_BLOCKS}


def test_a_hand_edited_table_fails_the_check(tmp_path):
    script, readme, doc = _copies(tmp_path)
    text = doc.read_text(encoding="utf-8")
    begin, end = "<!-- solvers:begin -->", "<!-- solvers:end -->"
    start, stop = text.index(begin), text.index(end)
    block = text[start:stop]
    row = next(line for line in block.splitlines() if line.startswith("| 0.5 px | `deck`, all cameras"))
    edited = row.replace("| 0.5 px | `deck`, all cameras | ", "| 0.5 px | `deck`, all cameras | 1", 1)
    doc.write_text(text[:start] + block.replace(row, edited) + text[stop:], encoding="utf-8")
    assert _check(script, readme, doc) == 1
    # rewriting puts the committed numbers back; prose outside the blocks is left as it is
    assert script.main(["--readme", str(readme), "--results-doc", str(doc)]) == 0
    assert doc.read_text(encoding="utf-8") == text


def test_a_typed_table_under_an_unknown_marker_is_refused(tmp_path):
    script, readme, doc = _copies(tmp_path)
    with doc.open("a", encoding="utf-8") as handle:
        handle.write("\n<!-- typed:begin -->\n| a | b |\n<!-- typed:end -->\n")
    with pytest.raises(SystemExit, match="no generator for the blocks typed"):
        _check(script, readme, doc)


def test_a_generated_block_whose_markers_are_gone_is_refused(tmp_path):
    script, readme, doc = _copies(tmp_path)
    text = doc.read_text(encoding="utf-8")
    doc.write_text(text.replace("<!-- render:end -->", ""), encoding="utf-8")
    with pytest.raises(SystemExit, match="render:end"):
        _check(script, readme, doc)


def _eval_metrics(variants: dict[str, float], mota: float) -> dict:
    """A ``patriot eval`` metrics record: per variant, one aircraft AC1 at ``in_spec_pct``."""
    asset = {
        "distance_median_m": 0.0812,
        "distance_p95_m": 0.16,
        "angle_median_deg": 0.114,
        "angle_p95_deg": None,
    }
    return {
        "pipelines": {
            name: {
                "overall": {"false_positives_per_frame": 0.25},
                "timing": {"median_ms": 2589.4, "stages_median_ms": {"detector": 1114.2, "read_images": 0.1}},
                "assets": {"AC1": {**asset, "in_spec_pct": pct}},
            }
            for name, pct in variants.items()
        },
        "tracking": {name: {"mota": mota, "idf1": 0.995, "id_switches": 2} for name in variants},
        "ground": None,
    }


def test_an_eval_table_has_a_row_group_per_report_and_variant(tmp_path):
    doc_tables = results_table_script().doc_tables
    for folder, metrics in (
        ("pifpaf", _eval_metrics({"pifpaf [deck+outline]": 100.0, "pifpaf [deck]": 26.0}, 0.36)),
        ("pifpaf-shufflenetv2", _eval_metrics({"pifpaf [deck+outline]": 93.5}, 1.0)),
    ):
        (tmp_path / folder).mkdir()
        (tmp_path / folder / "metrics.json").write_text(json.dumps(metrics))
    lines = doc_tables.eval_table(("pifpaf*/metrics.json",), tmp_path).splitlines()
    link = f"[pifpaf]({tmp_path.name}/pifpaf/report.md)"
    assert lines[2] == (
        f"| {link} | `pifpaf [deck+outline]` | AC1 | 100.0 | 0.081 / 0.160 | 0.11 / — | 0.25 "
        "| 0.36 / 0.99 / 2 | 2589 (detector 1114) |"
    )
    assert lines[3].startswith("|  | `pifpaf [deck]` | AC1 | 26.0 |")
    # the second report folder is a row group of its own, no code for it
    assert lines[4].startswith(f"| [pifpaf-shufflenetv2]({tmp_path.name}/pifpaf-shufflenetv2/report.md) |")
    assert "| 93.5 |" in lines[4] and "| 1.00 / 0.99 / 2 |" in lines[4]
    assert len(lines) == 5
    with pytest.raises(SystemExit, match="no evaluation report matches"):
        doc_tables.eval_table(("higherhrnet*/metrics.json",), tmp_path)


def test_a_people_table_shows_each_class_of_each_variant(tmp_path):
    doc_tables = results_table_script().doc_tables
    person = {"assets": 10, "within_spec_pct": 90.8, "within_spec_seen_pct": 98.5, "distance_median_m": 0.0931,
              "distance_p95_m": 0.24, "heading_scored": False, "heading_median_deg": None,
              "heading_p95_deg": None, "id_switches": 0, "false_positives_per_frame": 0.0,
              "role_frames": 400, "role_correct_pct": 97.24, "role_unknown_pct": 2.76, "role_wrong_pct": 0.0}  # fmt: skip
    tractor = {**person, "assets": 2, "heading_scored": True, "heading_median_deg": 1.34, "heading_p95_deg": 4.0,
               "id_switches": None, "role_frames": 0}  # fmt: skip
    (tmp_path / "oracle").mkdir()
    metrics = {"ground": {"oracle σ=0.5px [deck]": {"person": person, "tractor": tractor}}}
    (tmp_path / "oracle" / "metrics.json").write_text(json.dumps(metrics))
    lines = doc_tables.ground_table(("oracle*/metrics.json",), tmp_path).splitlines()
    assert lines[2] == (
        f"| [oracle]({tmp_path.name}/oracle/report.md) | `oracle σ=0.5px [deck]` | person (10) "
        "| 90.8 | 98.5 | 0.093 / 0.240 | not scored | 0 | 0.00 | 97.2 / 2.8 / 0.0 |"
    )
    assert lines[3] == "|  |  | tractor (2) | 90.8 | 98.5 | 0.093 / 0.240 | 1.3 / 4.0 | — | 0.00 | — |"
