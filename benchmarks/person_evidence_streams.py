"""Ghost people of the evidence rules (:data:`people_ghosts.EVIDENCE_RULES`) on the validation
streams of :mod:`patriot.evaluation.ghost_crew`: synthetic boxes of the island rig's seven cameras,
real crew seen by each camera with probability 0.9 at U(0.6, 0.95) and false boxes far denser
than the people detector's on the renders (one-frame boxes at U(0.3, 0.9), 0.3 a camera frame;
flickering boxes; a marking found every third frame), through the run's ground stage (the birth
evidence as ``--evidence`` says, :func:`people_ghosts.evidence_config`) and the run's tracker with
each rule, and with each rule's hits alone (no evidence) beside it. Per rule: ghost people a step, the slowest confirmation of a real person (s) and the ID
switches. ``--part I/N`` scores every N-th rule from the I-th (0-based) and merges the rows into
``--out``, so that the grid runs in short pieces. Writes JSON atomically.

    PYTHONPATH=src .venv/bin/python benchmarks/person_evidence_streams.py --part 0/3
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import asdict, replace
from pathlib import Path
from unittest import mock

from people_ghosts import EVIDENCE_RULES, evidence_config, rule_key

from patriot.evaluation import ghost_crew
from patriot.evaluation.ghost_crew import VALIDATION_SEEDS, ghost_stream, score_stream
from patriot.io import write_json
from patriot.pipelines.ground_assets import GroundAssetPlacer, GroundConfig
from patriot.pipelines.runner import default_tracker
from patriot.tracking.lifecycle import DETECTED_PERSON_LIFECYCLE, Lifecycle

RESULT = Path(__file__).parent / "results" / "person_evidence_streams.json"


def score(rule: Lifecycle, streams, config: GroundConfig) -> dict:
    """The rule's row over ``streams`` with the ground stage's ``config``."""

    def tracker():
        made = default_tracker()
        made.config.lifecycles = {"person": rule}
        return made

    # score_stream builds the run's ground stage: here the one of ``config``
    with mock.patch.object(ghost_crew, "GroundAssetPlacer", lambda: GroundAssetPlacer(config)):
        scores = [score_stream(stream, tracker) for stream in streams]
    return {
        **rule_key(rule),
        "ghosts_per_step": round(sum(s.ghosts for s in scores) / sum(s.steps for s in scores), 4),
        "slowest_confirm_s": round(max(s.slowest_confirm_s for s in scores), 3),
        "id_switches": sum(s.id_switches for s in scores),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--part", default="0/1", help="I/N: every N-th rule from the I-th (default 0/1)")
    parser.add_argument("--evidence", choices=("default", "scores", "off"), default="default")
    parser.add_argument("--out", type=Path, default=RESULT)
    parser.add_argument("--missing", action="store_true", help="score only the rules --out lacks")
    args = parser.parse_args(argv)
    try:
        first, every = (int(v) for v in args.part.split("/"))
        assert 0 <= first < every
    except (ValueError, AssertionError):
        print(
            f"benchmarks/person_evidence_streams.py: --part {args.part!r}: need I/N with 0 <= I < N",
            file=sys.stderr,
        )
        return 2
    config = replace(GroundConfig(), person_evidence=evidence_config(args.evidence))
    streams = [ghost_stream(seed) for seed in VALIDATION_SEEDS]
    by_hits = (replace(rule, confirm_evidence=None) for rule in EVIDENCE_RULES)
    rules = list(dict.fromkeys((DETECTED_PERSON_LIFECYCLE, *by_hits, *EVIDENCE_RULES)))[first::every]
    rows = json.loads(args.out.read_text())["rows"] if args.out.is_file() else []
    if args.missing:
        kept = [{k: r[k] for k in rule_key(rules[0])} for r in rows]
        rules = [rule for rule in rules if rule_key(rule) not in kept]
    for rule in rules:
        row = score(rule, streams, config)
        rows = [r for r in rows if {k: r[k] for k in rule_key(rule)} != rule_key(rule)] + [row]
        print(json.dumps(row), flush=True)
    write_json(
        args.out,
        {
            "seeds": list(VALIDATION_SEEDS),
            "person_evidence": None if config.person_evidence is None else asdict(config.person_evidence),
            "rows": rows,
        },
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
