"""Write a labels-only dataset (SPEC 3 layout without images) by projecting the keypoint models.

The oracle pipeline reads only labels, so this exercises data → solver → fusion → tracker → eval
without the renderer. Visibility is 2 inside the image and 0 outside (no occlusion test).
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from pathlib import Path

import numpy as np

from patriot.assets import load_aircraft
from patriot.geometry.camera import Camera, in_image, project_points, save_cameras

Trajectory = Callable[[float], tuple[float, float, float]]  # t → (x, y, yaw_deg)


def model_to_deck(points: np.ndarray, x: float, y: float, yaw_deg: float) -> np.ndarray:
    c, s = math.cos(math.radians(yaw_deg)), math.sin(math.radians(yaw_deg))
    R = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    return points @ R.T + np.array([x, y, 0.0])


def write_label_dataset(
    root: Path,
    cameras: list[Camera],
    assets: dict[str, Trajectory],
    *,
    frames: int,
    fps: float = 5.0,
    hidden: Callable[[str, str, float], bool] = lambda asset, camera, t: False,
) -> Path:
    """assets: id → trajectory (all F/A-18s, wings spread); ``hidden`` drops an asset from a camera."""
    model = load_aircraft("fa18")
    root.mkdir(parents=True, exist_ok=True)
    save_cameras(root / "cameras.json", cameras)
    images, annotations, truth_lines = [], [], []
    for frame in range(frames):
        t = frame / fps
        truth_assets = []
        for asset_id, trajectory in assets.items():
            x, y, yaw = trajectory(t)
            truth_assets.append(
                {"id": asset_id, "class": "fa18", "x": x, "y": y, "yaw_deg": yaw, "confidence": 1}
            )
        truth_lines.append(json.dumps({"frame": frame, "t": t, "camera": None, "assets": truth_assets}))
        for camera in cameras:
            image_id = len(images) + 1
            images.append(
                {
                    "id": image_id,
                    "file_name": f"frames/{camera.name}/{frame:06d}.png",
                    "width": camera.width,
                    "height": camera.height,
                    "camera": camera.name,
                    "frame": frame,
                    "t": t,
                }
            )
            for asset_id, trajectory in assets.items():
                if hidden(asset_id, camera.name, t):
                    continue
                x, y, yaw = trajectory(t)
                pixels, depth = project_points(camera, model_to_deck(model.points_spread, x, y, yaw))
                visible = in_image(camera, pixels, depth)
                if visible.sum() == 0:
                    continue
                v = np.where(visible, 2, 0)
                keypoints = np.column_stack([np.where(visible[:, None], pixels, 0.0), v]).ravel().tolist()
                annotations.append(
                    {
                        "id": len(annotations) + 1,
                        "image_id": image_id,
                        "category_id": 1,
                        "asset_id": asset_id,
                        "keypoints": keypoints,
                        "num_keypoints": int(visible.sum()),
                        "bbox": [0, 0, 1, 1],
                        "area": 1,
                        "iscrowd": 0,
                        "pose": {"x": x, "y": y, "yaw_deg": yaw},
                    }
                )
    categories = [
        {
            "id": 1,
            "name": "fa18",
            "supercategory": "aircraft",
            "keypoints": list(model.keypoint_names),
            "skeleton": [[a + 1, b + 1] for a, b in model.skeleton],
        }
    ]
    (root / "annotations.json").write_text(
        json.dumps({"images": images, "annotations": annotations, "categories": categories})
    )
    (root / "truth.jsonl").write_text("\n".join(truth_lines) + "\n")
    return root
