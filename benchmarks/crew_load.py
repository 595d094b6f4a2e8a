"""Benchmark of the tracked oracle pipeline's time per time step as the deck crew grows.

The deck: :func:`patriot.synth.crew_load.crew_load_scenario` (20 aircraft, 3 of them taxiing, 10
tow tractors, 60 crew walking beside the taxiing aircraft, standing in groups, crossing behind
parked tails and about the deck), cut to 0, 15, 30, 45 and 60 people with the aircraft and tractors
unchanged (:func:`patriot.synth.crew_load.with_people`). Each cut is rendered at ``--scale`` for
``--frames`` frames (all 7 cameras of the island rig) and run through the ``oracle`` pipeline and
the run's tracker (:func:`patriot.pipelines.runner.run_pipeline`). Per time step the benchmark
takes the stages that grow with the crew from the run's timings: ``solver+fusion`` (the aircraft
solve and their fusion, fixed here), ``ground`` (placing and fusing the people's and tractors'
boxes), ``vehicle_outline`` (the tractors' outline fits, fixed here but for the crew that hides
them; ``--vehicle-budget-s`` and ``--vehicle-max-fits`` bound it, :class:`VehicleOutlineConfig`)
and ``tracking`` (the tracker's update). Each cut is run once untimed (warm-up: imports,
caches), then ``--repeats`` times; a step's stage time is the fastest of its repeats (the machine
may be shared: the rest is other processes' time), and ``cpu_s_per_step`` is the process's CPU
time per step of the whole run (``time.process_time``), the least of the repeats.

The growth exponent is the least-squares slope of log(time per step) on log(assets on the deck)
(people + 30 fixed assets: at 0 people the deck still holds 30), and of the people-dependent part
alone (time − time at 0 people) on log(people) over the counts where it is positive; sub-linear
when the latter slope is under 1 (``sub_linear``: on the CPU clock, which other processes on the
machine disturb least). ``stage_growth_all_assets``: each stage's own slope on log(assets). The 1-, 5- and 15-minute load averages before and after the runs say
how busy the machine was (the timings are wall clock). Writes benchmarks/results/crew_load.json
(``--out``) atomically.

    PYTHONPATH=src .venv/bin/python benchmarks/crew_load.py --scale 0.25 --frames 5
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from patriot.data.rendered import RenderedDataset
from patriot.errors import PatriotError
from patriot.io import write_json
from patriot.pipelines.oracle import OraclePipeline
from patriot.pipelines.runner import run_pipeline
from patriot.pipelines.vehicle_outline import VehicleOutlineConfig
from patriot.synth.crew_load import CrewLoad, crew_load_scenario, with_people
from patriot.synth.dataset import RenderOptions, render_scenario
from patriot.synth.scenario import load_scenario

PEOPLE = (0, 15, 30, 45, 60)
STAGES = ("solver+fusion", "ground", "vehicle_outline", "tracking")
RESULT = Path(__file__).parent / "results" / "crew_load.json"


def slope(x: list[float], y: list[float]) -> float:
    """Least-squares slope of log(y) on log(x) (``numpy.polyfit``, degree 1)."""
    return float(np.polyfit(np.log(x), np.log(y), 1)[0])


def growth_exponents(rows: list[dict], clock: str) -> dict:
    """The log-log slopes (module doc) of one clock's time per step: over all assets, and of the
    crew's own part over the people; ``sub_linear`` when the latter is under 1."""
    times = [row[clock] for row in rows]
    crew = [(row["people"], row[clock] - times[0]) for row in rows if row["people"] > 0]
    crew = [(n, extra) for n, extra in crew if extra > 0]
    crew_slope = slope([n for n, _ in crew], [extra for _, extra in crew]) if len(crew) >= 2 else None
    return {
        "all_assets": round(slope([row["assets"] for row in rows], times), 3),
        "crew_part": None if crew_slope is None else round(crew_slope, 3),
        "crew_part_points": len(crew),
        "sub_linear": None if crew_slope is None else crew_slope < 1.0,
    }


def pipeline(vehicles: VehicleOutlineConfig) -> OraclePipeline:
    """The oracle pipeline with the vehicles' outline fit set to ``vehicles``."""
    oracle = OraclePipeline()
    config = replace(oracle.ground.config, vehicle_outline=vehicles)
    oracle.ground = replace(oracle.ground, config=config)
    return oracle


def measure(
    people: int, frames: int, scale: float, work: Path, repeats: int, vehicles: VehicleOutlineConfig
) -> dict:
    """Render the cut with ``people`` crew, run it, and return its per-step stage medians [s]."""
    load = CrewLoad(duration_s=frames / CrewLoad.fps)
    scenario = load_scenario(with_people(crew_load_scenario(load), people))
    out = work / f"people_{people:02d}"
    if not (out / "annotations.json").exists():
        render_scenario(scenario, out, RenderOptions(scale=scale, progress=False))
    dataset = RenderedDataset(out)
    run_pipeline(dataset, pipeline(vehicles), progress=False)  # warm-up: imports, caches, first solves
    runs, cpu = [], []
    for _ in range(repeats):
        start = time.process_time()
        runs.append(run_pipeline(dataset, pipeline(vehicles), progress=False))
        cpu.append((time.process_time() - start) / len(dataset))
    # per step, the fastest of the repeats: what the work costs, less the time other processes took
    steps = [
        {name: min(run.timings[i].get(name, 0.0) for run in runs) for name in STAGES}
        for i in range(len(dataset))
    ]
    per_stage = {name: statistics.median(step[name] for step in steps) for name in STAGES}
    per_step = [sum(step.values()) for step in steps]
    run = runs[-1]
    tracked = run.tracked[-1].assets
    return {
        "people": people,
        "assets": len(scenario.assets),
        "steps_timed": len(steps),
        "step_s_median": statistics.median(per_step),
        "step_s_min": min(per_step),
        "cpu_s_per_step": min(cpu),
        "stages_s_median": per_stage,
        "vehicle_fits_per_step_median": statistics.median(
            float(run.counts[i].get("vehicle_outline_fits", 0)) for i in range(len(dataset))
        ),
        "vehicles_unrefined_per_step_median": statistics.median(
            float(run.counts[i].get("vehicle_outline_unrefined", 0)) for i in range(len(dataset))
        ),
        "tracked_people_last_step": sum(a.class_name == "person" for a in tracked),
        "tracked_assets_last_step": len(tracked),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--scale", type=float, default=0.25, help="render scale (default 0.25)")
    parser.add_argument("--frames", type=int, default=5, help="frames per cut, the first untimed (default 5)")
    parser.add_argument("--repeats", type=int, default=3, help="timed runs per cut (default 3)")
    parser.add_argument(
        "--renders", type=Path, help="keep the renders here and reuse them (default: a temp dir)"
    )
    parser.add_argument("--out", type=Path, default=RESULT, help=f"result file (default {RESULT})")
    parser.add_argument("--vehicle-budget-s", type=float, help="the vehicle fits' seconds a step")
    parser.add_argument("--vehicle-max-fits", type=int, help="the vehicle fits a step")
    args = parser.parse_args()
    try:
        vehicles = VehicleOutlineConfig(
            budget_s=args.vehicle_budget_s, max_fits_per_step=args.vehicle_max_fits
        )
    except PatriotError as error:
        raise SystemExit(f"crew_load: {error}") from None
    load_before = os.getloadavg()
    with tempfile.TemporaryDirectory(prefix="crew-load-") as temp:
        work = args.renders or Path(temp)
        rows = [measure(n, args.frames, args.scale, work, args.repeats, vehicles) for n in PEOPLE]
    load_after = os.getloadavg()
    fixed = rows[0]["assets"]
    growth = {clock: growth_exponents(rows, clock) for clock in ("step_s_median", "cpu_s_per_step")}
    result = {
        "what": "tracked oracle pipeline, time per time step (solver+fusion + ground + vehicle_outline + "
        "tracking) vs deck crew",
        "vehicle_outline": {
            "budget_s": vehicles.budget_s,
            "max_fits_per_step": vehicles.max_fits_per_step,
            "min_px_per_m": vehicles.min_px_per_m,
        },
        "scale": args.scale,
        "frames": args.frames,
        "cameras": 7,
        "fixed_assets": fixed,
        "rows": rows,
        "growth": growth,
        "stage_growth_all_assets": {
            name: round(slope([r["assets"] for r in rows], [r["stages_s_median"][name] for r in rows]), 3)
            for name in STAGES
        },
        "sub_linear": growth["cpu_s_per_step"]["sub_linear"],
        "load_average_before": [round(v, 2) for v in load_before],
        "load_average_after": [round(v, 2) for v in load_after],
        "cpu_count": os.cpu_count(),
        "machine": platform.processor() or platform.machine(),
    }
    write_json(args.out, result)
    first, last = rows[0], rows[-1]
    print(
        f"step {first['step_s_median'] * 1e3:.0f} → {last['step_s_median'] * 1e3:.0f} ms (cpu "
        f"{first['cpu_s_per_step'] * 1e3:.0f} → {last['cpu_s_per_step'] * 1e3:.0f} ms) for {PEOPLE[0]} → "
        f"{PEOPLE[-1]} people; growth {growth} → {args.out}"
    )


if __name__ == "__main__":
    main()
