"""A new aircraft's type from its first step, on the renderer's own frame: two F/A-18s whose every
detection names the wrong type. No track seeds their keypoint sets yet, so the solver fits every
aircraft type to them (:func:`patriot.pipelines.solving.candidate_types`), and the type that fits
the keypoints wins over the detector's vote from the first step, at the render's true poses."""

from __future__ import annotations

import math
from dataclasses import replace

from patriot.pipelines.oracle import OraclePipeline
from patriot.pipelines.outline import OutlineConfig, OutlineRefiner
from patriot.pipelines.runner import process_step
from patriot.pipelines.solving import estimate_from_keypoints
from patriot.tracking import DeckTracker, TrackerConfig

AIRCRAFT = ("fa18", "e2", "mh60")


class MislabelledOracle:
    """The oracle's true keypoints (0.5 px noise) as a detector that names every aircraft an
    MH-60 would give them, through the keypoint pipelines' solve and outline stage, seeded by the
    tracker."""

    needs_images = True
    uses_track_hints = True
    name = "oracle (named mh60)+outline"

    def __init__(self):
        self.oracle = OraclePipeline(noise_px=0.5, solver="deck")
        self.refiner = OutlineRefiner(OutlineConfig(workers=1))

    def process(self, frame_set, cameras, images=None, hints=None):
        keypoints = [replace(k, class_name="mh60") for k in self.oracle.keypoints(frame_set)]
        return estimate_from_keypoints(
            frame_set, cameras, keypoints, "deck", {}, priors=hints, images=images, outline=self.refiner
        )


def test_an_aircraft_the_detector_names_wrongly_is_its_true_type_from_the_first_step(outline_clip):
    """Three steps (0.1 s apart) of the clip's frame: at each, one track per true F/A-18, an
    F/A-18 within 0.1 m of the truth (0.5 px keypoint noise on a solve over three cameras moves
    the pose by centimetres), and the first step's fused poses carry the keypoint fits of all three
    types, the F/A-18's with the lowest RMS."""
    frame = outline_clip.frames()[0]
    truth = [a for a in frame.truth.assets if a.class_name == "fa18"]
    assert len(truth) == 2
    tracker = DeckTracker(TrackerConfig(confirm_at_start=True, high_confidence=0.3))
    pipeline = MislabelledOracle()
    for step in range(3):
        moment = replace(frame, t=frame.t + 0.1 * step)
        result = process_step(moment, outline_clip.camera_by_name, pipeline, tracker)
        if step == 0:
            fused = [p for p in result.estimate.poses if p.class_name in AIRCRAFT]
            assert len(fused) == 2
            for pose in fused:
                fits = {fit.class_name: fit.rms_px for fit in pose.type_evidence.fits}
                assert set(fits) == set(AIRCRAFT)
                assert fits["fa18"] == min(fits.values())
                assert [name for name, _ in pose.type_evidence.votes] == ["mh60"] * len(pose.cameras)
        tracks = [t for t in result.tracked.assets if t.class_name in AIRCRAFT]
        assert len(tracks) == 2, f"step {step}: {[(t.class_name, t.x, t.y) for t in tracks]}"
        for true in truth:
            nearest = min(tracks, key=lambda t: math.hypot(t.x - true.x, t.y - true.y))
            assert nearest.class_name == "fa18", f"step {step}: {nearest.class_name}"
            assert math.hypot(nearest.x - true.x, nearest.y - true.y) < 0.1
            assert nearest.type_confidence > 0.5  # over the detector's steady MH-60 vote
