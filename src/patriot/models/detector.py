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

``grouped_classes``: classes scored as one (torchvision scores each class of a region on its own,
after a softmax over all of them). An aircraft the box head cannot place among the types splits
its probability over them (an MH-60 at 0.25, an F/A-18 at 0.2 on the same region) and falls under
a per-class threshold although the region is surely an aircraft; grouped, the region's score is
the sum of the group's probabilities (the probability that it is *some* aircraft), its class the
group's most probable one with that class's box, and non-maximum suppression runs over the group
as one class (two types' boxes of one region are one detection). The other classes keep
torchvision's per-class scores. The type is then the pipelines' to decide from the keypoints.
"""

from __future__ import annotations

import types
from dataclasses import asdict, dataclass

import numpy as np
import torch
import torch.nn.functional as F
from torchvision.models.detection import FasterRCNN, fasterrcnn_mobilenet_v3_large_fpn
from torchvision.models.detection.anchor_utils import AnchorGenerator
from torchvision.models.detection.faster_rcnn import FastRCNNPredictor, TwoMLPHead
from torchvision.ops import boxes as box_ops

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
    grouped_classes: tuple[str, ...] = ()

    def to_json(self) -> dict:
        return asdict(self)

    @classmethod
    def from_json(cls, data: dict) -> DetectorConfig:
        values = dict(data)
        values["class_names"] = tuple(values["class_names"])
        values["anchor_sizes"] = tuple(values["anchor_sizes"])
        values["grouped_classes"] = tuple(values.get("grouped_classes", ()))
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
    group = [config.class_names.index(name) + 1 for name in config.grouped_classes]
    if group:
        model.roi_heads.postprocess_detections = types.MethodType(
            lambda heads, *args: grouped_postprocess(heads, *args, group=group), model.roi_heads
        )
    return model


def grouped_postprocess(
    heads,
    class_logits: torch.Tensor,
    box_regression: torch.Tensor,
    proposals: list[torch.Tensor],
    image_shapes: list[tuple[int, int]],
    *,
    group: list[int],
) -> tuple[list[torch.Tensor], list[torch.Tensor], list[torch.Tensor]]:
    """torchvision's ``RoIHeads.postprocess_detections`` with the labels of ``group`` scored as one
    (module docstring). class_logits: (R, C) over every image's R proposals; box_regression
    (R, 4 C); proposals: per image (r, 4) boxes of the network's input, pixels. Returns per image
    the boxes (d, 4), scores (d,) and labels (d,), best first, at most ``detections_per_img``."""
    device = class_logits.device
    classes = class_logits.shape[-1]
    per_image = [boxes.shape[0] for boxes in proposals]  # shape, not len: traced as a size in ONNX
    decoded = heads.box_coder.decode(box_regression, proposals).reshape(-1, classes, 4)
    probabilities = F.softmax(class_logits, -1)
    group_index = torch.tensor(group, device=device)
    in_group = torch.zeros(
        classes, dtype=torch.bool, device=device
    )  # a lookup, not torch.isin: ONNX has no isin
    in_group[group_index] = True
    others = torch.tensor([c for c in range(1, classes) if c not in group], device=device, dtype=torch.long)
    all_boxes, all_scores, all_labels = [], [], []
    for boxes, scores, shape in zip(
        decoded.split(per_image, 0), probabilities.split(per_image, 0), image_shapes, strict=True
    ):
        boxes = box_ops.clip_boxes_to_image(boxes, shape)
        group_scores = scores[:, group_index]
        best = group_scores.argmax(dim=1)
        group_labels = group_index[best]
        rows = torch.arange(boxes.shape[0], device=device)
        candidate_boxes = [boxes[rows, group_labels]]
        candidate_scores = [group_scores.sum(dim=1)]
        candidate_labels = [group_labels]
        if len(others):
            candidate_boxes.append(boxes[:, others].reshape(-1, 4))
            candidate_scores.append(scores[:, others].reshape(-1))
            candidate_labels.append(others.view(1, -1).expand(boxes.shape[0], -1).reshape(-1))
        boxes = torch.cat(candidate_boxes)
        scores = torch.cat(candidate_scores)
        labels = torch.cat(candidate_labels)
        keep = torch.where(scores > heads.score_thresh)[0]
        boxes, scores, labels = boxes[keep], scores[keep], labels[keep]
        keep = box_ops.remove_small_boxes(boxes, min_size=1e-2)
        boxes, scores, labels = boxes[keep], scores[keep], labels[keep]
        nms_group = torch.where(in_group[labels], torch.zeros_like(labels), labels)
        keep = box_ops.batched_nms(boxes, scores, nms_group, heads.nms_thresh)[: heads.detections_per_img]
        all_boxes.append(boxes[keep])
        all_scores.append(scores[keep])
        all_labels.append(labels[keep])
    return all_boxes, all_scores, all_labels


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
