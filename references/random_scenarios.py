"""Random training scenes for `patriot render`, and merging their renders into one training set.

A stand-in until `patriot synth` ships: each scene puts 2–5 F/A-18s (wings spread or folded, random
livery), 1–4 people and 0–2 tractors at random places on the deck (inside the outline, clear of the
island, aircraft ≥ 20 m apart), each moving up to 8 m and turning up to ±60° over the scene, under a
random sun and weather. The evaluation scenario (two-aircraft-occlusion) is not among them.

    .venv/bin/python references/random_scenarios.py scenes --out runs/scenes --count 40 --seed 1
    for s in runs/scenes/*.json; do .venv/bin/patriot render $s --out runs/renders/$(basename $s .json) --scale 0.5; done
    .venv/bin/python references/random_scenarios.py merge runs/renders/scene_0* --out runs/data/train
"""

from __future__ import annotations

import argparse
import shutil
from pathlib import Path

import numpy as np
from matplotlib.path import Path as Polygon

from patriot.assets import load_deck
from patriot.io import read_json, write_json

LIVERIES = ("navy-grey", "dark-grey", "light-grey", "tan", "blue", "white")
JERSEYS = ("yellow", "green", "blue", "purple", "red", "brown", "white")


def free_spot(rng: np.random.Generator, taken: list[np.ndarray], clearance: float) -> np.ndarray:
    """A deck point inside the outline, ≥ 14 m from the island, ≥ ``clearance`` from ``taken``."""
    deck = load_deck()
    low = deck.outline.min(axis=0) + np.array([40.0, 0.0])
    high = deck.outline.max(axis=0) - np.array([10.0, 0.0])
    island_low, island_high = deck.island_footprint.min(axis=0) - 14, deck.island_footprint.max(axis=0) + 14
    outline = Polygon(deck.outline)
    for _ in range(1000):
        point = rng.uniform(low, high)
        margin = point + np.array([[0, 0], [8, 0], [-8, 0], [0, 8], [0, -8]])
        if not outline.contains_points(margin).all():
            continue
        if ((point > island_low) & (point < island_high)).all():
            continue
        if all(np.linalg.norm(point - other) >= clearance for other in taken):
            return point
    raise RuntimeError("no free spot on the deck")


def asset(
    rng: np.random.Generator, asset_id: str, class_name: str, start: np.ndarray, duration: float
) -> dict:
    yaw = float(rng.uniform(-180, 180))
    step = {"fa18": 8.0, "person": 4.0, "tractor": 6.0}[class_name]
    end = start + rng.uniform(-step, step, 2)
    turn = float(rng.uniform(-60, 60))
    record: dict = {
        "id": asset_id,
        "class": class_name,
        "keyframes": [
            {
                "t": 0,
                "x": round(float(start[0]), 2),
                "y": round(float(start[1]), 2),
                "yaw_deg": round(yaw, 1),
            },
            {
                "t": duration,
                "x": round(float(end[0]), 2),
                "y": round(float(end[1]), 2),
                "yaw_deg": round(yaw + turn, 1),
            },
        ],
    }
    if class_name == "fa18":
        record["wings"] = "folded" if rng.random() < 0.3 else "spread"
        record["paint"] = str(rng.choice(LIVERIES))
        record["side_number"] = str(int(rng.integers(100, 400)))
    else:
        record["paint"] = str(rng.choice(JERSEYS if class_name == "person" else LIVERIES))
    return record


def scene(index: int, seed: int, frames: int = 5, fps: float = 0.5) -> dict:
    rng = np.random.default_rng([seed, index])
    duration = (frames - 1) / fps
    assets, taken = [], []
    for kind, count, clearance in (
        ("fa18", int(rng.integers(2, 6)), 20.0),
        ("tractor", int(rng.integers(0, 3)), 8.0),
        ("person", int(rng.integers(1, 5)), 3.0),
    ):
        for k in range(count):
            spot = free_spot(rng, taken, clearance)
            taken.append(spot)
            assets.append(asset(rng, f"{kind[:2].upper()}{k + 1}", kind, spot, duration))
    return {
        "name": f"scene_{index:03d}",
        "fps": fps,
        "duration_s": duration,
        "seed": int(seed * 1000 + index),
        "environment": {
            "sun_elevation_deg": round(float(rng.uniform(15, 75)), 1),
            "sun_azimuth_deg": round(float(rng.uniform(-180, 180)), 1),
            "overcast": round(float(rng.uniform(0, 0.8)), 2),
            "haze": round(float(rng.uniform(0, 0.3)), 2),
        },
        "rig": "island",
        "assets": assets,
    }


def merge(renders: list[Path], out: Path) -> None:
    """One training set from several render directories: ``out/<render name>/`` holds each render's
    frames, ``out/annotations.json`` all labels (ids renumbered, file names prefixed)."""
    out.mkdir(parents=True, exist_ok=True)
    images, annotations, categories = [], [], None
    for render in renders:
        coco = read_json(render / "annotations.json")
        categories = categories or coco["categories"]
        if coco["categories"] != categories:
            raise SystemExit(f"{render}: categories differ from the first render's")
        target = out / render.name
        if not target.exists():
            shutil.copytree(render, target)
        id_map = {}
        for image in coco["images"]:
            id_map[image["id"]] = len(images) + 1
            images.append(
                {
                    **image,
                    "id": id_map[image["id"]],
                    "file_name": f"{render.name}/{image['file_name']}",
                    "scene": render.name,
                }
            )
        for ann in coco["annotations"]:
            annotations.append({**ann, "id": len(annotations) + 1, "image_id": id_map[ann["image_id"]]})
    shutil.copy(renders[0] / "cameras.json", out / "cameras.json")
    write_json(
        out / "annotations.json",
        {"images": images, "annotations": annotations, "categories": categories},
        indent=None,
    )
    print(f"merged {len(renders)} renders: {len(images)} images, {len(annotations)} annotations → {out}")


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    verbs = parser.add_subparsers(dest="verb", required=True)
    make = verbs.add_parser("scenes", help="write random scenario files")
    make.add_argument("--out", type=Path, required=True)
    make.add_argument("--count", type=int, default=40)
    make.add_argument("--seed", type=int, default=1)
    make.add_argument("--frames", type=int, default=5)
    join = verbs.add_parser("merge", help="merge render directories into one training set")
    join.add_argument("renders", type=Path, nargs="+")
    join.add_argument("--out", type=Path, required=True)
    args = parser.parse_args()
    if args.verb == "scenes":
        args.out.mkdir(parents=True, exist_ok=True)
        for index in range(args.count):
            write_json(args.out / f"scene_{index:03d}.json", scene(index, args.seed, args.frames))
        print(f"wrote {args.count} scenarios to {args.out}")
    else:
        merge(sorted(args.renders), args.out)


if __name__ == "__main__":
    main()
