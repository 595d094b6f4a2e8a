"""The networks (no training code here: that is :mod:`patriot.training` and ``references/``).

- :mod:`~patriot.models.detector`: Faster R-CNN MobileNetV3-FPN (boxes + classes).
- :mod:`~patriot.models.people`: the centre-point people detector (small people on whole frames).
- :mod:`~patriot.models.hrnet`: HRNet top-down keypoint heatmaps.
- :mod:`~patriot.models.encdec`: the encoder-decoder with a yaw-bin head.
- :mod:`~patriot.models.higherhrnet`, :mod:`~patriot.models.pifpaf`: the bottom-up networks.
- :mod:`~patriot.models.checkpoint`: saving and loading trained weights with their provenance.
"""

from __future__ import annotations

from typing import Any

from torch import nn

MODEL_NAMES = ("detector", "hrnet", "encdec", "higherhrnet", "pifpaf", "people")


def config_from_json(name: str, data: dict[str, Any]) -> Any:
    """The config dataclass of model ``name`` from its JSON form."""
    if name == "detector":
        from patriot.models.detector import DetectorConfig

        return DetectorConfig.from_json(data)
    if name == "hrnet":
        from patriot.models.hrnet import HRNetConfig

        return HRNetConfig.from_json(data)
    if name == "encdec":
        from patriot.models.encdec import EncDecConfig

        return EncDecConfig.from_json(data)
    if name == "higherhrnet":
        from patriot.models.higherhrnet import HigherHRNetConfig

        return HigherHRNetConfig.from_json(data)
    if name == "pifpaf":
        from patriot.models.pifpaf import PifPafConfig

        return PifPafConfig.from_json(data)
    if name == "people":
        from patriot.models.people import PeopleConfig

        return PeopleConfig.from_json(data)
    raise ValueError(f"unknown model {name!r} (known: {', '.join(MODEL_NAMES)})")


def build_model(name: str, config: Any) -> nn.Module:
    """A randomly initialised network ``name`` from its config dataclass."""
    if name == "detector":
        from patriot.models.detector import build_detector

        return build_detector(config)
    if name == "hrnet":
        from patriot.models.hrnet import HRNetKeypoints

        return HRNetKeypoints(config)
    if name == "encdec":
        from patriot.models.encdec import EncoderDecoder

        return EncoderDecoder(config)
    if name == "higherhrnet":
        from patriot.models.higherhrnet import HigherHRNet

        return HigherHRNet(config)
    if name == "pifpaf":
        from patriot.models.pifpaf import PifPaf

        return PifPaf(config)
    if name == "people":
        from patriot.models.people import build_people_detector

        return build_people_detector(config)
    raise ValueError(f"unknown model {name!r} (known: {', '.join(MODEL_NAMES)})")
