"""The synthetic-vs-real training experiment (``patriot experiment sim2real``).

No real carrier footage is at hand, so a second domain stands in for it: Blender Cycles images
(path-traced light and shadows, weathered paint, puddles on the deck, :mod:`patriot.synth.blender_renderer`)
of aircraft whose airframes differ from the model PATRIOT fits (part scales 2–4 % off, stores,
antennas, chocks: :mod:`patriot.synth.meshes.airframe`, recorded in the truth), through harsher
camera effects. The stages, each kept in ``DIR`` so that a rerun resumes after the last one done:

1. ``DIR/data/real/{train,val}``: the "real" training set, ``patriot synth --renderer
   blender-fast --perturb-airframes`` (or a COCO keypoints dataset given instead, e.g. footage
   labelled in CVAT or Label Studio and brought in by ``patriot import``);
   ``DIR/data/synthetic_mix/train``: synthetic images to mix with it, ``patriot synth`` (the
   OpenGL renderer, nominal airframes: the generator of data D, other scenes);
2. ``DIR/data/real_test``: the held-out "real" test clip, the scripted scenario
   ``synth/scenarios/sim2real/clip.json`` (three aircraft, one passing another, crew, a tractor)
   rendered in Cycles with its perturbed airframes and :data:`REAL_CAMERA_EFFECTS`;
   ``DIR/data/synthetic_test``: the same clip through the OpenGL renderer with nominal airframes
   and the scenario's own effects (the synthetic domain the shipped networks were trained in);
3. ``DIR/train/<network>-<regime>.pt``: each network trained four ways — ``synthetic`` (the
   shipped weights, trained on synthetic data D only), ``real`` (from scratch on the real set,
   ``scratch_epochs``), ``synthetic+real`` (the shipped weights fine-tuned on the real set,
   ``patriot train --init``) and ``synthetic+real-mixed`` (the shipped weights fine-tuned on the
   real set and the synthetic mix together, every batch drawn from both);
4. ``DIR/scores/<clip>/<network>-<regime>.json``: each trained network's pipeline on each test
   clip: keypoint OKS AP (pycocotools, the keypoint file's sigmas) and pixel errors of its
   keypoints, its detections per image and their confidence, and the pose rows without the
   outline refinement, with it on the nominal mesh, and with it on each aircraft's true mesh
   (:mod:`patriot.evaluation.sim2real_scoring`);
5. ``DIR/report.md``, ``DIR/metrics.json``, ``DIR/plots/``.

Each stage records its inputs in ``DIR/stages/<stage>.json``; a stage whose record matches is
skipped, one whose inputs changed is done again (and every stage after it).
"""

from __future__ import annotations

import json
import math
import sys
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

from patriot.errors import PatriotError
from patriot.evaluation.sim2real_scoring import score_network, training_summary
from patriot.io import read_json, write_json
from patriot.outputs import OutputDir, mark_output_dir, prepare_output_dir

REGIMES = ("synthetic", "real", "synthetic+real", "synthetic+real-mixed")
FINE_TUNED = ("synthetic+real", "synthetic+real-mixed")  # the regimes that start from the shipped weights
MIX_SEED_OFFSET = 1000  # the synthetic mix's scenes: seed + this, so none is a real scene's twin
# what a score record holds: a stage scored by older code is scored again
SCORING = {"keypoints": ["oks_ap", "oks_ap50", "oks_median", "detections"], "version": 2}
CLIPS = ("real_test", "synthetic_test")
# Camera effects of the "real" test clip: a noisier sensor, a little motion blur, under-exposure
# and stronger JPEG than the synthetic clip's (the scenario's own: noise 2, JPEG 90)
REAL_CAMERA_EFFECTS = {
    "noise": 3.5,
    "motion_blur_px": 1.5,
    "exposure_ev": -0.3,
    "jpeg_quality": 75,
    "calibration_jitter_deg": 0.05,
}
IN_SPEC = "position within 1 m and heading within 0.5°"


@dataclass(frozen=True)
class NetworkRecipe:
    """How one keypoint network is trained and run: its ``patriot train`` model, the pipeline that
    runs it, the shipped weights (the synthetic regime), batch size, input size and extra options."""

    model: str
    pipeline: str
    shipped: str  # file under patriot/weights
    batch_size: int
    input_size: int
    extra: tuple[str, ...] = ()


NETWORKS: dict[str, NetworkRecipe] = {
    "hrnet": NetworkRecipe("hrnet", "hrnet", "hrnet.pt", 16, 192),
    # the ShuffleNetV2 pifpaf (pifpaf_shufflenet.pt), trained on windows as its shipped weights were
    "pifpaf": NetworkRecipe(
        "pifpaf",
        "pifpaf",
        "pifpaf_shufflenet.pt",
        8,
        640,
        ("--crop", "320", "--backbone", "shufflenet_v2_x1_0", "--confidence-loss", "balanced"),
    ),
}


@dataclass(frozen=True)
class Sim2RealConfig:
    """The experiment's options (``patriot experiment sim2real --help``). Sizes in images, frames
    and epochs; ``scale``: of the 1920×1080 rig for every rendered image."""

    out: Path
    scale: float = 0.3
    real_scenes: int = 20
    cameras_per_scene: int = 3
    real_val_fraction: float = 0.1
    real_data: Path | None = None  # a COCO keypoints dataset (train/ and val/, or one) instead of rendering
    test_frames: int | None = 10
    test_cameras: tuple[str, ...] = ("pano_1", "pano_2")
    networks: tuple[str, ...] = ("hrnet", "pifpaf")
    epochs: int = 6  # the fine-tuning regimes'
    scratch_epochs: int = 20  # the real regime's, from scratch
    mix_scenes: int = 20  # random scenes of the synthetic mix (× cameras_per_scene images)
    scratch_lr: float = 1e-3
    finetune_lr: float = 3e-4
    warmup_steps: int = 5
    seed: int = 0
    threads: int | None = None
    renderer: str = "blender-fast"
    force: bool = False
    progress: bool = True

    def validate(self) -> None:
        """Every option checked before any work: a one-line PatriotError naming the first problem."""
        if not 0.05 <= self.scale <= 1.0:
            raise PatriotError(f"--scale must be in [0.05, 1], got {self.scale}")
        if self.real_scenes < 2:
            raise PatriotError(f"--real-scenes must be at least 2, got {self.real_scenes}")
        if self.cameras_per_scene < 1:
            raise PatriotError(f"--cameras-per-scene must be at least 1, got {self.cameras_per_scene}")
        if not 0.0 < self.real_val_fraction < 1.0:
            raise PatriotError(f"--real-val-fraction must be in (0, 1), got {self.real_val_fraction}")
        if self.test_frames is not None and self.test_frames < 2:
            raise PatriotError(f"--test-frames must be at least 2, got {self.test_frames}")
        if self.epochs < 1:
            raise PatriotError(f"--epochs must be at least 1, got {self.epochs}")
        if self.scratch_epochs < 1:
            raise PatriotError(f"--scratch-epochs must be at least 1, got {self.scratch_epochs}")
        if self.mix_scenes < 1:
            raise PatriotError(f"--mix-scenes must be at least 1, got {self.mix_scenes}")
        for name, lr in (("--scratch-lr", self.scratch_lr), ("--finetune-lr", self.finetune_lr)):
            if not (math.isfinite(lr) and lr > 0):
                raise PatriotError(f"{name} must be a positive number, got {lr}")
        unknown = [n for n in self.networks if n not in NETWORKS]
        if unknown or not self.networks:
            raise PatriotError(
                f"--networks: unknown network {unknown[0] if unknown else '(none)'!r} "
                f"(choose from {', '.join(NETWORKS)})"
            )
        if self.real_data is not None:
            real_splits(self.real_data)  # refuses a directory that is no dataset
        rig = {c.name for c in clip_scenario(real=False).cameras}
        missing = [c for c in self.test_cameras if c not in rig]
        if missing or not self.test_cameras:
            raise PatriotError(
                f"--test-cameras: unknown camera {missing[0] if missing else '(none)'!r} "
                f"(the clip's rig has: {', '.join(sorted(rig))})"
            )


# ------------------------------------------------------------------------------------- datasets


def clip_file() -> Path:
    """The test clip's scenario file (a scripted scenario in no validation or evaluation suite)."""
    return Path(str(resources.files("patriot.synth") / "scenarios" / "sim2real" / "clip.json"))


def clip_scenario(real: bool):
    """The test clip: with its perturbed airframes (``real``) or every aircraft nominal."""
    from patriot.synth.scenario import scenario_from_json

    data = read_json(clip_file())
    if not real:
        data = {k: v for k, v in data.items() if k != "airframes"}
    return scenario_from_json(
        data, str(clip_file()), base_dir=clip_file().parent, default_name="sim2real-clip"
    )


def real_splits(root: Path) -> tuple[Path, Path | None]:
    """(train, val) of a given real dataset: ``root/train`` and ``root/val`` when it has them
    (``patriot synth``'s layout), else ``root`` itself with no validation split."""
    root = Path(root)
    if (root / "train" / "annotations.json").is_file():
        val = root / "val"
        return root / "train", val if (val / "annotations.json").is_file() else None
    if (root / "annotations.json").is_file():
        return root, None
    raise PatriotError(
        f"--real-data {root}: no annotations.json (nor train/annotations.json): not a COCO keypoints "
        "dataset as patriot import or patriot synth writes"
    )


# --------------------------------------------------------------------------------------- stages


class Stages:
    """What is done in ``DIR``: ``DIR/stages/<name>.json`` holds the inputs a stage was done with."""

    def __init__(self, root: Path) -> None:
        self.root = root / "stages"

    def done(self, name: str, key: dict[str, Any]) -> bool:
        path = self.root / f"{_safe(name)}.json"
        return path.is_file() and read_json(path) == json.loads(json.dumps(key))

    def mark(self, name: str, key: dict[str, Any]) -> None:
        write_json(self.root / f"{_safe(name)}.json", key)


def _safe(name: str) -> str:
    return name.replace("/", "__").replace("+", "_plus_")


def say(message: str) -> None:
    """One line of progress on stderr."""
    print(f"patriot experiment sim2real: {message}", file=sys.stderr, flush=True)


@dataclass
class Experiment:
    """The experiment's run over ``config`` (module doc); :meth:`run` does every stage not yet done."""

    config: Sim2RealConfig
    train: Callable[[list[str]], int]  # `patriot train`'s arguments → its exit status
    target: OutputDir = field(init=False)

    def __post_init__(self) -> None:
        self.config.validate()
        self.target = prepare_output_dir(
            self.config.out,
            "experiment sim2real",
            force=self.config.force,
            inputs=[self.config.real_data],
        )
        self.root = self.target.path
        self.stages = Stages(self.root)

    # keys: what each stage's output depends on
    def real_key(self) -> dict[str, Any]:
        c = self.config
        if c.real_data is not None:
            return {"real_data": str(Path(c.real_data).resolve())}
        return {
            "scenes": c.real_scenes,
            "cameras_per_scene": c.cameras_per_scene,
            "val_fraction": c.real_val_fraction,
            "scale": c.scale,
            "seed": c.seed,
            "renderer": c.renderer,
        }

    def mix_key(self) -> dict[str, Any]:
        c = self.config
        return {
            "scenes": c.mix_scenes,
            "cameras_per_scene": c.cameras_per_scene,
            "scale": c.scale,
            "seed": c.seed + MIX_SEED_OFFSET,
            "renderer": "gl",
        }

    def clip_key(self, clip: str) -> dict[str, Any]:
        c = self.config
        return {
            "clip": clip,
            "scenario": read_json(clip_file()),
            "frames": c.test_frames,
            "cameras": list(c.test_cameras),
            "scale": c.scale,
            "renderer": c.renderer if clip == "real_test" else "gl",
            "effects": REAL_CAMERA_EFFECTS if clip == "real_test" else None,
        }

    def train_key(self, network: str, regime: str) -> dict[str, Any]:
        c = self.config
        if regime == "synthetic":
            return {"network": network, "weights": NETWORKS[network].shipped}
        key = {
            "network": network,
            "regime": regime,
            "data": self.real_key(),
            "epochs": c.epochs if regime in FINE_TUNED else c.scratch_epochs,
            "lr": c.finetune_lr if regime in FINE_TUNED else c.scratch_lr,
            "warmup_steps": c.warmup_steps,
            "seed": c.seed,
            "recipe": asdict(NETWORKS[network]),
        }
        if regime == "synthetic+real-mixed":
            key["mix"] = self.mix_key()
        return key

    def run(self) -> tuple[dict[str, dict[str, dict[str, Any]]], dict[str, Any]]:
        """Every stage (those done with the same inputs skipped); returns the scores per clip,
        network and regime, and the datasets' summary (what the report is written from)."""
        mark_output_dir(self.target)
        train_dir, val_dir = self.real_data()
        mix_dir = self.synthetic_mix()
        clips = {clip: self.test_clip(clip) for clip in CLIPS}
        checkpoints = {
            (network, regime): self.trained(network, regime, train_dir, val_dir, mix_dir)
            for network in self.config.networks
            for regime in REGIMES
        }
        scores: dict[str, dict[str, dict[str, Any]]] = {}
        for (network, regime), checkpoint in checkpoints.items():
            for clip, clip_dir in clips.items():
                scores.setdefault(clip, {}).setdefault(network, {})[regime] = self.scored(
                    clip, clip_dir, network, regime, checkpoint
                )
        summary = self.dataset_summary(train_dir, val_dir, mix_dir)
        summary["training"] = {
            network: {regime: training_summary(checkpoints[(network, regime)]) for regime in REGIMES}
            for network in self.config.networks
        }
        return scores, summary

    # --------------------------------------------------------------------------------- stage 1, 2

    def real_data(self) -> tuple[Path, Path | None]:
        c = self.config
        if c.real_data is not None:
            say(f"[1/5] real training set: {c.real_data} (given)")
            return real_splits(c.real_data)
        out = self.root / "data" / "real"
        key = self.real_key()
        if not self.stages.done("real", key):
            from patriot.synth.randomize import SynthOptions, synthesize

            say(
                f"[1/5] rendering the real training set: {c.real_scenes} scenes × ≤ {c.cameras_per_scene} "
                f"cameras with {c.renderer}, perturbed airframes (resumable)"
            )
            options = SynthOptions(
                scenes=c.real_scenes,
                seed=c.seed,
                val_fraction=c.real_val_fraction,
                scale=c.scale,
                max_burst=1,
                cameras_per_scene=c.cameras_per_scene,
                perturb_airframes=True,
                renderer=c.renderer,
                progress=c.progress,
            )
            synthesize(prepare_output_dir(out, "synth", force=True), options)
            self.stages.mark("real", key)
        else:
            say(f"[1/5] real training set: {out} (done)")
        return out / "train", out / "val"

    def synthetic_mix(self) -> Path:
        """The synthetic images the mixed regime trains on beside the real set: ``patriot synth``
        with the OpenGL renderer and nominal airframes (data D's generator), its own scenes."""
        c = self.config
        out = self.root / "data" / "synthetic_mix"
        key = self.mix_key()
        if self.stages.done("synthetic_mix", key):
            say(f"[1/5] synthetic mix: {out} (done)")
            return out / "train"
        from patriot.synth.randomize import SynthOptions, synthesize

        say(
            f"[1/5] rendering the synthetic mix: {c.mix_scenes} scenes × ≤ {c.cameras_per_scene} cameras with gl"
        )
        options = SynthOptions(
            scenes=c.mix_scenes,
            seed=key["seed"],
            val_fraction=0.0,
            scale=c.scale,
            max_burst=1,
            cameras_per_scene=c.cameras_per_scene,
            renderer="gl",
            progress=c.progress,
        )
        synthesize(prepare_output_dir(out, "synth", force=True), options)
        self.stages.mark("synthetic_mix", key)
        return out / "train"

    def test_clip(self, clip: str) -> Path:
        from patriot.synth.dataset import RenderOptions, render_scenario
        from patriot.synth.scenario import Effects

        c = self.config
        out = self.root / "data" / clip
        key = self.clip_key(clip)
        if self.stages.done(clip, key):
            say(f"[2/5] {clip} clip: {out} (done)")
            return out
        real = clip == "real_test"
        say(f"[2/5] rendering the {clip} clip with {key['renderer']} (resumable)")
        options = RenderOptions(
            scale=c.scale,
            cameras=list(c.test_cameras),
            max_frames=c.test_frames,
            progress=c.progress,
            effects=Effects(**REAL_CAMERA_EFFECTS) if real else None,
            renderer=key["renderer"],
        )
        render_scenario(clip_scenario(real), prepare_output_dir(out, "render", force=True), options)
        self.stages.mark(clip, key)
        return out

    # ------------------------------------------------------------------------------------ stage 3

    def trained(
        self, network: str, regime: str, train_dir: Path, val_dir: Path | None, mix_dir: Path
    ) -> Path:
        from patriot.pipelines.weights import weights_dir

        recipe = NETWORKS[network]
        if regime == "synthetic":
            return weights_dir() / recipe.shipped
        c = self.config
        name = f"{network}-{regime}"
        checkpoint = self.root / "train" / f"{_safe(name)}.pt"
        key = self.train_key(network, regime)
        if self.stages.done(f"train/{name}", key) and checkpoint.is_file():
            say(f"[3/5] {name}: {checkpoint} (done)")
            return checkpoint
        if not self.stages.done(f"train/{name}.started", key):  # other inputs: start afresh
            checkpoint.unlink(missing_ok=True)
            self.stages.mark(f"train/{name}.started", key)
        data = [str(train_dir), str(mix_dir)] if regime == "synthetic+real-mixed" else [str(train_dir)]
        args = [
            "train",
            recipe.model,
            "--data",
            *data,
            "--out",
            str(checkpoint),
            "--epochs",
            str(key["epochs"]),
            "--batch-size",
            str(recipe.batch_size),
            "--lr",
            f"{key['lr']:g}",
            "--warmup-steps",
            str(c.warmup_steps),
            "--seed",
            str(c.seed),
            "--input-size",
            str(recipe.input_size),
            "--val-limit",
            "60",
            "--resume",
            *recipe.extra,
        ]
        args += ["--val", str(val_dir)] if val_dir is not None else ["--no-val"]
        if regime in FINE_TUNED:
            args += ["--init", str(weights_dir() / recipe.shipped)]
        if c.threads:
            args += ["--threads", str(c.threads)]
        if not c.progress:
            args.append("--no-progress")
        say(f"[3/5] training {name} (resumable): patriot {' '.join(args)}")
        status = self.train(args)
        if status != 0:
            raise PatriotError(f"training {name} stopped (exit status {status}); run the same command again")
        self.stages.mark(f"train/{name}", key)
        return checkpoint

    # ------------------------------------------------------------------------------------ stage 4

    def scored(
        self, clip: str, clip_dir: Path, network: str, regime: str, checkpoint: Path
    ) -> dict[str, Any]:
        name = f"{clip}/{network}-{regime}"
        path = self.root / "scores" / clip / f"{_safe(f'{network}-{regime}')}.json"
        key = {
            "clip": self.clip_key(clip),
            "train": self.train_key(network, regime),
            "seed": self.config.seed,
            "scoring": SCORING,
        }
        if self.stages.done(f"scores/{name}", key) and path.is_file():
            say(f"[4/5] {name}: (done)")
            return read_json(path)
        say(f"[4/5] scoring {network} ({regime}) on the {clip} clip")
        # the synthetic clip's aircraft are the nominal meshes: there the true mesh is the nominal one
        meshes = ("nominal", "true") if clip == "real_test" else ("nominal",)
        record = score_network(clip_dir, NETWORKS[network].pipeline, checkpoint, meshes, self.config.seed)
        write_json(path, record)
        self.stages.mark(f"scores/{name}", key)
        return record

    def dataset_summary(self, train_dir: Path, val_dir: Path | None, mix_dir: Path) -> dict[str, Any]:
        def count(root: Path | None) -> dict[str, int] | None:
            if root is None:
                return None
            data = read_json(root / "annotations.json")
            return {"images": len(data.get("images", [])), "annotations": len(data.get("annotations", []))}

        def where(path: Path) -> str:  # inside DIR: relative to it, so the record travels with it
            path = Path(path).absolute()
            return str(path.relative_to(self.root)) if self.root in path.parents else str(path)

        return {
            "real_train": {"dir": where(train_dir), **(count(train_dir) or {})},
            "real_val": None if val_dir is None else {"dir": where(val_dir), **(count(val_dir) or {})},
            "synthetic_mix": {"dir": where(mix_dir), **(count(mix_dir) or {})},
            **{
                clip: {"dir": where(self.root / "data" / clip), **(count(self.root / "data" / clip) or {})}
                for clip in CLIPS
            },
        }


def run_experiment(
    config: Sim2RealConfig, train: Callable[[list[str]], int]
) -> tuple[dict[str, dict[str, dict[str, Any]]], dict[str, Any]]:
    """Run (or resume) the experiment's stages, training through ``train`` (the ``patriot train``
    verb: its arguments → its exit status); returns :meth:`Experiment.run`'s scores and datasets."""
    return Experiment(config, train).run()
