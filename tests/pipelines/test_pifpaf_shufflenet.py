"""The shipped ShuffleNetV2 pifpaf (``weights/pifpaf_shufflenet.pt``, chosen with ``--checkpoint``)
on a rendered frame of the built-in scenario: the real-time backbone at its own input size finds
the aircraft. Its accuracy is measured in docs/results.md (``benchmarks/pifpaf_backbones.py`` and
the ``builtin/pifpaf-shufflenet`` report), not here."""

from __future__ import annotations

import math

import torch

from patriot.data.rendered import FrameSet
from patriot.pipelines.registry import build_pipeline
from patriot.weights.records import SHIPPED_DIR

torch.set_num_threads(1)

WEIGHTS = SHIPPED_DIR / "pifpaf_shufflenet.pt"
# The CPU pilot's keypoint-only poses are metres and tens of degrees off (docs/results.md): within
# 3 m says the network found that aircraft, not a deck marking next to it; the nearest other
# F/A-18 is 42 m away, so one aircraft's estimate cannot pass for the other.
FOUND_WITHIN_M = 3.0


def test_the_shufflenet_pifpaf_finds_both_aircraft(outline_scene):
    cameras, images, truth = outline_scene
    pipeline = build_pipeline("pifpaf", checkpoint=WEIGHTS, runtime="torch", outline=False)
    assert pipeline.config.backbone == "shufflenet_v2_x1_0" and pipeline.config.input_size == (640, 352)
    frame_set = FrameSet(frame=0, t=0.0, image_paths={name: None for name in images})
    estimate = pipeline.process(frame_set, cameras, images)
    fa18 = [pose for pose in estimate.poses if pose.class_name == "fa18"]
    assert len(truth) == 2
    for true in truth:
        nearest = min(math.hypot(pose.x - true.x, pose.y - true.y) for pose in fa18)
        assert nearest < FOUND_WITHIN_M, (true.id, nearest)
