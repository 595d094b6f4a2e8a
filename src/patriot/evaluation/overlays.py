"""Overlays of a pipeline's estimates on the camera images, for checking a run by eye: per image,
each keypoint set the network found (dots shaded by confidence, its crop box), the tracked pose's
aircraft model projected (its skeleton, in the track's colour, with the track id) and the true
pose's model projected (thin white), so a yaw or position error shows as the two skeletons'
offset. Contact sheets tile a time step's cameras.
"""

from __future__ import annotations

import sys
import zlib
from pathlib import Path

import cv2
import numpy as np
from tqdm import tqdm

from patriot.assets import load_aircraft
from patriot.data.rendered import RenderedDataset
from patriot.geometry.camera import Camera, in_image, project_points
from patriot.outputs import OutputDir, output_directory, prepare_output_dir
from patriot.pipelines.runner import RunResult, load_images
from patriot.pipelines.track_hints import pose_keypoints_on_deck
from patriot.records import DeckPose, Keypoints
from patriot.synth.overlay import PALETTE, SHIFT, contact_sheet, fixed_point

TRUTH_COLOR = (255, 255, 255)  # BGR
BOX_COLOR = (0, 200, 255)


def _draw_skeleton(
    image: np.ndarray, pose: DeckPose, camera: Camera, color: tuple[int, int, int], thick: int
) -> np.ndarray | None:
    """Draw the pose's model skeleton where ``camera`` sees it; returns the drawn keypoints
    (n, 2) pixels, or None when nothing of it is in view."""
    points = pose_keypoints_on_deck(pose)
    if points is None:
        return None
    pixels, depth = project_points(camera, points)
    drawable = in_image(camera, pixels, depth)
    if not drawable.any():
        return None
    for a, b in load_aircraft(pose.class_name).skeleton:
        if drawable[a] and drawable[b]:
            cv2.line(
                image, fixed_point(*pixels[a]), fixed_point(*pixels[b]), color, thick, cv2.LINE_AA, SHIFT
            )
    return pixels[drawable]


def draw_estimates(
    image: np.ndarray,
    camera: Camera,
    keypoint_sets: list[Keypoints],
    tracked: list[DeckPose],
    truth: list[DeckPose],
) -> np.ndarray:
    """A copy of ``image`` (H, W, 3) BGR with this camera's keypoint sets, the tracked poses'
    models and the true poses' models drawn on it."""
    out = image.copy()
    scale = max(1.0, out.shape[1] / 960.0)
    thick = max(1, round(1.5 * scale))
    for pose in truth:
        _draw_skeleton(out, pose, camera, TRUTH_COLOR, 1)
    for pose in tracked:
        color = PALETTE[zlib.crc32(pose.id.encode()) % len(PALETTE)]
        drawn = _draw_skeleton(out, pose, camera, color, thick)
        if drawn is not None:
            anchor = drawn.min(axis=0)
            cv2.putText(
                out, pose.id, (int(anchor[0]), max(12, int(anchor[1]) - 6)),
                cv2.FONT_HERSHEY_SIMPLEX, 0.45 * scale, color, thick, cv2.LINE_AA,
            )  # fmt: skip
    for keypoints in keypoint_sets:
        if keypoints.camera != camera.name:
            continue
        if keypoints.box is not None:
            x0, y0, x1, y1 = (float(v) for v in keypoints.box)
            cv2.rectangle(out, fixed_point(x0, y0), fixed_point(x1, y1), BOX_COLOR, 1, cv2.LINE_AA, SHIFT)
        for (x, y), confidence in zip(keypoints.xy, keypoints.confidence, strict=True):
            if confidence > 0:
                shade = (0, int(80 + 175 * min(1.0, float(confidence))), 0)
                cv2.circle(
                    out, fixed_point(x, y), round(2.5 * scale * (1 << SHIFT)), shade, -1, cv2.LINE_AA, SHIFT
                )
    return out


def write_estimate_overlays(
    dataset: RenderedDataset,
    run: RunResult,
    out_dir: Path | OutputDir,
    time_steps: int = 6,
    progress: bool = True,
    force: bool = False,
) -> int:
    """For ``time_steps`` time steps spread over the run: every camera's overlay
    (``OUT/<frame>_<camera>.png``) and the step's contact sheet (``OUT/sheet_<frame>.png``),
    written atomically (an existing OUT is replaced only when empty, a PATRIOT output, or with
    ``force``). Returns the number of overlays."""
    target = (
        out_dir
        if isinstance(out_dir, OutputDir)
        else prepare_output_dir(out_dir, "overlays", force=force, inputs=[dataset.root])
    )
    frames = dataset.frames()
    tracked = {record.frame: record.assets for record in run.tracked}
    chosen = np.unique(np.linspace(0, len(frames) - 1, min(time_steps, len(frames))).round().astype(int))
    written = 0
    with output_directory(target) as tmp:
        for index in tqdm(chosen, desc="overlays", unit="step", file=sys.stderr, disable=not progress):
            frame_set = frames[index]
            images = load_images(frame_set.image_paths)
            truth = frame_set.truth.assets if frame_set.truth is not None else []
            sheet = []
            for name, image in images.items():
                overlay = draw_estimates(
                    image,
                    dataset.camera_by_name[name],
                    run.keypoints.get(frame_set.frame, []),
                    tracked.get(frame_set.frame, []),
                    truth,
                )
                caption = f"{name} frame {frame_set.frame} ({run.pipeline})"
                cv2.putText(
                    overlay, caption, (8, 22), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (255, 255, 255), 2, cv2.LINE_AA
                )
                cv2.imwrite(str(tmp / f"{frame_set.frame:06d}_{name}.png"), overlay)
                sheet.append(overlay)
                written += 1
            cv2.imwrite(
                str(tmp / f"sheet_{frame_set.frame:06d}.png"), contact_sheet(sheet, columns=4, width=480)
            )
    return written
