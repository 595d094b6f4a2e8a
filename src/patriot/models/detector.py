"""The detector: torchvision's Faster R-CNN with a MobileNetV3-Large FPN backbone, trained from
scratch (``weights=None, weights_backbone=None`` always: nothing is downloaded, here or on a ship).

Changes to torchvision's ``fasterrcnn_mobilenet_v3_large_fpn``, each for this project's data and size:

- ``min_size=360, max_size=640`` by default: a 1920×1080 frame goes in at 640×360 (the default
  800 px input doubles the CPU time);
- smaller anchors (16–256 px instead of 32–512: aircraft are 20–200 px and people a few px at that
  input size), still 5 sizes × 3 aspect ratios so the RPN head is torchvision's own;
- ``test_proposals`` (300 instead of 1000) region proposals per image at inference: a deck frame
  holds tens of objects, and the box head's CPU time grows with the proposals;
- ``rois_per_image``: the region proposals sampled per training image for the box head (torchvision's
  512 by default; fewer make a CPU step faster);
- a box head of ``representation_size`` (256 instead of 1024) features: the stock head alone has
  13.9 M parameters, this one 3.3 M, so a checkpoint stays within 25 MB.

Class label ``i + 1`` is ``class_names[i]`` (0 is the background).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
import torch
from torchvision.models.detection import FasterRCNN, fasterrcnn_mobilenet_v3_large_fpn
from torchvision.models.detection.anchor_utils import AnchorGenerator
from torchvision.models.detection.faster_rcnn import FastRCNNPredictor, TwoMLPHead

from patriot.data.crops import apply_affine, fit_size, image_to_tensor_layout, invert_affine, resize_image
from patriot.records import Detections


@dataclass(frozen=True)
class DetectorConfig:
    """What builds the network (stored in its checkpoint). Sizes in pixels."""

    class_names: tuple[str, ...]
    min_size: int = 360
    max_size: int = 640
    anchor_sizes: tuple[int, ...] = (16, 32, 64, 128, 256)
    representation_size: int = 256
    score_threshold: float = 0.05
    detections_per_image: int = 50
    test_proposals: int = 300
    rois_per_image: int = 512

    def to_json(self) -> dict:
        return asdict(self)

    @classmethod
    def from_json(cls, data: dict) -> DetectorConfig:
        values = dict(data)
        values["class_names"] = tuple(values["class_names"])
        values["anchor_sizes"] = tuple(values["anchor_sizes"])
        return cls(**values)


def build_detector(config: DetectorConfig) -> FasterRCNN:
    """A randomly initialised Faster R-CNN MobileNetV3-Large-FPN for ``config.class_names``."""
    num_classes = len(config.class_names) + 1
    model = fasterrcnn_mobilenet_v3_large_fpn(
        weights=None,
        weights_backbone=None,
        num_classes=num_classes,
        min_size=config.min_size,
        max_size=config.max_size,
        box_score_thresh=config.score_threshold,
        box_detections_per_img=config.detections_per_image,
        rpn_pre_nms_top_n_test=max(config.test_proposals, 1000),
        rpn_post_nms_top_n_test=config.test_proposals,
        box_batch_size_per_image=config.rois_per_image,
    )
    feature_maps = len(model.rpn.anchor_generator.sizes)
    model.rpn.anchor_generator = AnchorGenerator(
        (tuple(config.anchor_sizes),) * feature_maps, ((0.5, 1.0, 2.0),) * feature_maps
    )
    resolution = model.roi_heads.box_roi_pool.output_size[0]
    channels = model.backbone.out_channels
    model.roi_heads.box_head = TwoMLPHead(channels * resolution**2, config.representation_size)
    model.roi_heads.box_predictor = FastRCNNPredictor(config.representation_size, num_classes)
    return model


@torch.no_grad()
def detect(
    model: FasterRCNN,
    config: DetectorConfig,
    images_bgr: dict[str, np.ndarray],
    device: torch.device | str = "cpu",
    score_threshold: float | None = None,
) -> dict[str, Detections]:
    """Run the detector on each camera's BGR uint8 image in one batch → :class:`Detections` per
    camera, boxes in the original image's pixels. Images are resized as in training
    (:func:`patriot.data.crops.resize_image`, area interpolation)."""
    model.eval()
    names = list(images_bgr)
    tensors, back = [], []
    for name in names:
        image = images_bgr[name]
        resized, affine = resize_image(
            image, fit_size(image.shape[1], image.shape[0], config.min_size, config.max_size)
        )
        tensors.append(torch.from_numpy(image_to_tensor_layout(resized)).to(device))
        back.append(invert_affine(affine))
    outputs = model(tensors) if tensors else []
    threshold = config.score_threshold if score_threshold is None else score_threshold
    result = {}
    for name, output, inverse in zip(names, outputs, back, strict=True):
        keep = output["scores"] >= threshold
        boxes = output["boxes"][keep].cpu().numpy().astype(float).reshape(-1, 2, 2)
        boxes = apply_affine(inverse, boxes).reshape(-1, 4)
        labels = output["labels"][keep].cpu().numpy()
        result[name] = Detections(
            camera=name,
            boxes=boxes,
            confidence=output["scores"][keep].cpu().numpy(),
            class_names=[config.class_names[int(label) - 1] for label in labels],
        )
    return result
