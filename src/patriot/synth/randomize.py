"""``patriot synth``: a randomized training/validation dataset, deterministic for a seed.

Each scene draws a deck layout (:mod:`patriot.synth.layouts`: parked rows of mostly folded-wing aircraft,
taxiing aircraft, crowded or sparse decks, crew and support equipment; ``layout`` fixes one, e.g. the
vehicle-rich ``equipment`` deck), light and weather, camera effects
(noise, blur, exposure, JPEG, a per-camera calibration error), a random subset of the rig's cameras
and a burst of 1 … N time steps at 5 Hz. Scene k depends only on (seed, k), so a bigger dataset
with the same seed starts with the same scenes.

Layout on disk::

    DIR/train/   a dataset directory as written by ``patriot render`` (cameras.json, frames/,
    DIR/val/     truth.jsonl, annotations.json), images and truth lines also carrying "scene"
    DIR/synth.json   the options and, per scene, its split, layout, conditions and cameras

The last round(N · val_fraction) scenes form the validation split (scenes are independent draws,
so any fixed choice is unbiased).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from patriot.assets import load_deck
from patriot.errors import PatriotError
from patriot.geometry.camera import Camera, in_image, project_points
from patriot.geometry.rigs import load_rig
from patriot.io import write_json
from patriot.outputs import OutputDir, check_partial_dir, prepare_output_dir, resumable_output_directory
from patriot.records import DeckPose
from patriot.synth.cameras import jitter_camera, scale_camera
from patriot.synth.dataset import render_pending
from patriot.synth.executor import Workers, open_pool
from patriot.synth.frame_store import FrameStore
from patriot.synth.frames import FrameJob, fingerprint
from patriot.synth.labeller import RENDERERS
from patriot.synth.layouts import ALL_LAYOUTS, LAYOUTS, VEHICLE_CLASSES, random_assets
from patriot.synth.meshes.airframe import draw_airframe
from patriot.synth.plan import NOISY_BYTES_PER_PIXEL, RenderPlan, check_plan
from patriot.synth.scenario import Effects, Environment, ScenarioAsset

BURST_FPS = 5.0


@dataclass
class SynthOptions:
    """What ``patriot synth`` makes (see the module docstring)."""

    scenes: int
    seed: int = 0
    val_fraction: float = 0.1
    scale: float = 1.0
    max_burst: int = 3
    cameras_per_scene: int = 3
    rig: str = "island"
    perturb_airframes: bool = False  # a seeded random airframe per aircraft (patriot.synth.meshes.airframe)
    renderer: str = (
        "gl"  # back end (patriot.synth.labeller.RENDERERS): "gl", or Cycles "blender", "blender-fast"
    )
    layout: str | None = None  # every scene this layout (one of ALL_LAYOUTS); None: the random mix
    progress: bool = True
    workers: Workers = field(default_factory=Workers)  # this process, or Ray workers

    def validate(self) -> None:
        if self.scenes < 1:
            raise PatriotError(f"--scenes must be at least 1, got {self.scenes}")
        if not 0.0 <= self.val_fraction < 1.0:
            raise PatriotError(f"--val-fraction must be in [0, 1), got {self.val_fraction}")
        if not 0.0 < self.scale <= 4.0:
            raise PatriotError(f"--scale must be in (0, 4], got {self.scale}")
        if self.max_burst < 1 or self.cameras_per_scene < 1:
            raise PatriotError("--max-burst and --cameras-per-scene must be at least 1")
        if self.layout is not None and self.layout not in ALL_LAYOUTS:
            raise PatriotError(f"--layout must be one of {', '.join(ALL_LAYOUTS)}, got {self.layout!r}")
        if self.renderer not in RENDERERS:
            raise PatriotError(f"--renderer must be one of {', '.join(RENDERERS)}, got {self.renderer!r}")


@dataclass
class SceneSpec:
    """One random scene: its assets, conditions, cameras and time steps."""

    index: int
    split: str
    layout: str
    assets: list[ScenarioAsset]
    environment: Environment
    effects: Effects
    cameras: list[str]
    times: list[float]
    jitter: dict[str, float] = field(default_factory=dict)

    def summary(self) -> dict[str, Any]:
        return {
            "scene": self.index,
            "split": self.split,
            "layout": self.layout,
            "assets": len(self.assets),
            "aircraft": sum(a.is_aircraft for a in self.assets),
            "environment": asdict(self.environment),
            "effects": asdict(self.effects),
            "cameras": self.cameras,
            "times": self.times,
        }


def random_environment(rng: np.random.Generator) -> Environment:
    """Sun from dusk to high noon, any azimuth; mostly clear, sometimes overcast, hazy or wet."""
    elevation = float(rng.uniform(2.0, 15.0) if rng.random() < 0.15 else rng.uniform(15.0, 75.0))
    return Environment(
        sun_elevation_deg=elevation,
        sun_azimuth_deg=float(rng.uniform(-180.0, 180.0)),
        overcast=float(rng.beta(0.8, 2.0)),
        haze=float(rng.uniform(0.4, 0.8) if rng.random() < 0.1 else rng.uniform(0.0, 0.3)),
        wet=float(rng.uniform(0.3, 1.0) if rng.random() < 0.2 else 0.0),
    )


def random_effects(rng: np.random.Generator) -> Effects:
    """Sensor noise always a little, blur and JPEG sometimes, exposure ± half a stop, jitter."""
    return Effects(
        noise=float(rng.uniform(0.5, 4.0)),
        motion_blur_px=float(rng.uniform(1.0, 5.0)) if rng.random() < 0.3 else 0.0,
        exposure_ev=float(np.clip(rng.normal(0.0, 0.4), -1.2, 1.2)),
        jpeg_quality=int(rng.integers(60, 96)) if rng.random() < 0.5 else 0,
        calibration_jitter_deg=float(rng.uniform(0.02, 0.15)),
        calibration_jitter_focal=float(rng.uniform(0.0, 0.003)),
    )


def assets_in_view(camera: Camera, assets: list[ScenarioAsset]) -> int:
    """How many of the assets' reference points (at their first keyframe) project into the image."""
    if not assets:
        return 0
    points = np.array([[a.keyframes[0].x, a.keyframes[0].y, 1.0] for a in assets])
    pixels, depth = project_points(camera, points)
    return int(in_image(camera, pixels, depth).sum())


def random_scene(index: int, options: SynthOptions, cameras: list[Camera], n_val: int) -> SceneSpec:
    """Scene ``index`` of a dataset with ``options`` (deterministic in (seed, index)).

    Cameras are drawn with weights 0.2 + the number of aircraft in their view (+ 0.1 per other
    asset; + 1 per vehicle on the ``equipment`` deck), so that most images show aircraft (or
    there, vehicles) and a few show an empty stretch of deck.
    """
    rng = np.random.default_rng([options.seed, index])
    layout = str(rng.choice(LAYOUTS, p=[0.3, 0.25, 0.25, 0.2]))
    if options.layout is not None:
        layout = options.layout
    burst = int(rng.integers(1, options.max_burst + 1))
    times = [i / BURST_FPS for i in range(burst)]
    assets = random_assets(load_deck(), rng, layout, times[-1])
    if options.perturb_airframes:  # drawn from (seed, scene, id) alone: the scene's draws stay as they are
        assets = [
            replace(a, airframe=draw_airframe(a.class_name, a.id, (options.seed, index), a.parked))
            if a.is_aircraft
            else a
            for a in assets
        ]
    environment = random_environment(rng)
    effects = random_effects(rng)
    count = min(options.cameras_per_scene, len(cameras))
    aircraft = [a for a in assets if a.is_aircraft]
    others = [a for a in assets if not a.is_aircraft]
    vehicles = [a for a in assets if a.class_name in VEHICLE_CLASSES]
    vehicle_weight = 1.0 if layout == "equipment" else 0.0
    weights = np.array(
        [
            0.2
            + assets_in_view(c, aircraft)
            + 0.1 * assets_in_view(c, others)
            + vehicle_weight * assets_in_view(c, vehicles)
            for c in cameras
        ]
    )
    chosen = sorted(rng.choice(len(cameras), size=count, replace=False, p=weights / weights.sum()))
    split = "val" if index >= options.scenes - n_val else "train"
    return SceneSpec(
        index, split, layout, assets, environment, effects, [cameras[i].name for i in chosen], times
    )


def synth_plan(options: SynthOptions, rig: list[Camera]) -> RenderPlan:
    """The most ``options`` can render: every scene with the longest burst (sensor noise always on)."""
    cameras = min(options.cameras_per_scene, len(rig))
    sizes = sorted({f"{c.width}×{c.height}" for c in rig})
    return RenderPlan(
        images=options.scenes * options.max_burst * cameras,
        pixels_per_image=float(np.mean([c.width * c.height for c in rig])),
        bytes_per_pixel=NOISY_BYTES_PER_PIXEL,
        detail=f"{options.scenes:,} scenes × {options.max_burst} steps × {cameras} cameras at {', '.join(sizes)}",
        at_most=True,
    )


def synthesize(
    out_dir: str | Path | OutputDir, options: SynthOptions, *, force: bool = False, yes: bool = False
) -> dict[str, Any]:
    """Render ``options.scenes`` random scenes into DIR/train and DIR/val; returns the manifest.

    Before any rendering: the options, the output directory (an existing one is replaced only when
    empty, a PATRIOT output, or with ``force``) and the largest plan the options allow (refused
    when the disk cannot hold it, and when large unless ``yes``; see :mod:`patriot.synth.plan`).
    The frames render in this process or on ``options.workers`` (Ray), into ``.DIR.partial``: a
    stopped run of the same options resumes there (:func:`patriot.outputs.resumable_output_directory`).
    """
    options.validate()
    rig = [scale_camera(c, options.scale) for c in load_rig(options.rig)]
    target = out_dir if isinstance(out_dir, OutputDir) else prepare_output_dir(out_dir, "synth", force=force)
    check_partial_dir(target)
    check_plan(synth_plan(options, rig), target.path, yes=yes, verb="synth")
    by_name = {c.name: c for c in rig}
    n_val = round(options.scenes * options.val_fraction)
    specs = [random_scene(i, options, rig, n_val) for i in range(options.scenes)]
    jobs = scene_jobs(specs, by_name, options.seed)
    manifest: dict[str, Any] = {"options": recorded_options(options), "scenes": []}
    info = {
        "generator": "patriot synth",
        "seed": options.seed,
        "scale": options.scale,
        "renderer": options.renderer,
    }
    work = fingerprint(jobs, renderer=options.renderer, info=info, rig=[asdict(c) for c in rig])
    with (
        open_pool(options.workers, options.renderer, "nimitz") as pool,
        resumable_output_directory(target, work) as build,
    ):
        store = FrameStore(build.path)
        render_pending(jobs, pool, store, build, "synth", options.progress)
        manifest["scenes"] = [spec.summary() for spec in specs]
        manifest["images"], manifest["annotations"] = {}, {}
        for split in ("train", "val"):
            frames = sum(1 for job in jobs if job.split == split)
            counts = store.assemble(split, frames, rig, {**info, "split": split})
            manifest["images"][split] = counts.images
            manifest["annotations"][split] = counts.annotations
        store.finish()
        write_json(build.path / "synth.json", manifest)
    return manifest


def scene_jobs(specs: list[SceneSpec], by_name: dict[str, Camera], seed: int) -> list[FrameJob]:
    """Every time step of every scene as a frame job, numbered in scene order within its split."""
    jobs = []
    frames = {"train": 0, "val": 0}
    for spec in specs:
        shooting = _shooting_cameras(spec, by_name, seed)
        for step, t in enumerate(spec.times):
            jobs.append(
                FrameJob(
                    spec.split,
                    frames[spec.split],
                    t,
                    tuple(spec.assets),
                    tuple(truth_pose(a, t) for a in spec.assets),
                    spec.environment,
                    spec.effects,
                    tuple(shooting),
                    tuple(by_name[c.name] for c in shooting),
                    tuple((seed, spec.index, step, i) for i in range(len(shooting))),
                    extra={"scene": spec.index},
                )
            )
            frames[spec.split] += 1
    return jobs


def recorded_options(options: SynthOptions) -> dict[str, Any]:
    """The options synth.json records: what the images depend on, not who rendered them."""
    recorded = {key: value for key, value in asdict(options).items() if key != "workers"}
    if not options.perturb_airframes:  # off: synth.json names no such option
        recorded.pop("perturb_airframes")
    if options.renderer == "gl":  # the default: synth.json names no renderer, as before it had one
        recorded.pop("renderer")
    if options.layout is None:  # the random mix: synth.json names no layout
        recorded.pop("layout")
    return recorded


def _shooting_cameras(spec: SceneSpec, by_name: dict[str, Camera], seed: int) -> list[Camera]:
    """The scene's cameras as they really are (jittered); cameras.json keeps the nominal ones."""
    rng = np.random.default_rng([seed, spec.index, 99])
    effects = spec.effects
    return [
        jitter_camera(by_name[name], effects.calibration_jitter_deg, effects.calibration_jitter_focal, rng)
        for name in spec.cameras
    ]


def truth_pose(asset: ScenarioAsset, t: float) -> DeckPose:
    """The asset's true pose at t [s], with its wings and (when perturbed) its airframe."""
    x, y, yaw = asset.pose_at(t)
    wings = asset.wings if asset.is_aircraft else None
    airframe = None if asset.airframe is None else asset.airframe.record()
    return DeckPose(asset.id, asset.class_name, x, y, yaw, 1.0, wings=wings, airframe=airframe)
