"""What an exported ONNX model records about itself, in the file's ``metadata_props`` (string
key → string value; lists and sizes as JSON), so that a pipeline can refuse a model that is not
the one it needs."""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, fields
from pathlib import Path

from patriot.errors import PatriotError

FORMAT = "patriot-onnx/1"

# The images every exported network takes (the torch networks' convention, kept in the graph).
NORMALISATION = "RGB float32 in [0, 1], NCHW; ImageNet mean/std applied inside the graph"


@dataclass(frozen=True)
class OnnxMetadata:
    """The record inside an exported model.

    ``input_size``: (width, height) in pixels of the images the network was exported and checked
    on (the detector: its resized frame; the top-down networks: the crop; the bottom-up ones:
    the resized frame). ``batch``: images per run when fixed at export (the detector's cameras
    per time step), 0 when any batch runs. ``outputs``: the graph's output names in order;
    ``output_dict``: whether the torch network returns them as a dict (else one tensor)."""

    model_name: str
    checkpoint_sha256: str
    classes: tuple[str, ...]
    keypoints: tuple[str, ...]
    input_size: tuple[int, int]
    batch: int
    outputs: tuple[str, ...]
    output_dict: bool
    normalisation: str = NORMALISATION
    format: str = FORMAT

    def to_props(self) -> dict[str, str]:
        """The ``metadata_props`` entries (all strings)."""
        out = {}
        for field in fields(self):
            value = getattr(self, field.name)
            out[field.name] = (
                value
                if isinstance(value, str)
                else json.dumps(list(value) if isinstance(value, tuple) else value)
            )
        return out

    @classmethod
    def from_props(cls, props: dict[str, str], where: str) -> OnnxMetadata:
        """Read the record back; a model without one (or of another format) is a one-line error."""
        if props.get("format") != FORMAT:
            raise PatriotError(f"{where}: not a patriot ONNX model (no {FORMAT!r} metadata)")
        try:
            values = {}
            for field in fields(cls):
                text = props[field.name]
                values[field.name] = text if field.type == "str" else json.loads(text)
            for name in ("classes", "keypoints", "input_size", "outputs"):
                values[name] = tuple(values[name])
            return cls(**values)
        except (KeyError, ValueError, TypeError) as exc:
            raise PatriotError(f"{where}: bad patriot ONNX metadata ({exc})") from None

    def check(self, where: str, **expected: object) -> None:
        """A one-line :class:`PatriotError` naming the first field that differs from ``expected``
        (keyword = field name, e.g. ``model_name="hrnet"``)."""
        for name, want in expected.items():
            got = getattr(self, name)
            want = tuple(want) if isinstance(want, list) else want  # type: ignore[arg-type]
            if got != want:
                raise PatriotError(
                    f"{where}: this ONNX model's {name} is {got!r}, the pipeline needs {want!r} "
                    "(export it again with `patriot export`)"
                )


def file_sha256(path: str | Path) -> str:
    """Hex sha256 of a file's bytes (the checkpoint an export came from)."""
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()
