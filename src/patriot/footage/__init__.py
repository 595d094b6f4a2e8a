"""Real footage: labelled COCO keypoints exports (CVAT, Label Studio, ...) imported into the SPEC 3
dataset layout (:mod:`~patriot.footage.coco_import`), so training and evaluation read real and
rendered datasets the same way."""
