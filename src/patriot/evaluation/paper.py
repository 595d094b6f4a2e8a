"""The published PATRIOT prototype's results, for comparison beside our own table.

These are the paper's numbers on the paper's own data (its Blender-rendered images of a simulated
panoramic island camera, two aircraft), not measurements of this code on our scenarios. In-spec
percentages are the range over the paper's two aircraft; a value the paper's summary does not give
is ``None`` and is shown as "—", never filled in.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class PaperRow:
    """One pipeline of the paper: in-spec % range over its two aircraft (low, high), median
    distance error in metres, median angle error in degrees, time per frame in milliseconds."""

    paper_name: str
    pipeline: str
    in_spec_pct: tuple[float, float]
    distance_median_m: float | None
    angle_median_deg: float | None
    time_ms: float | None


PAPER_ROWS: tuple[PaperRow, ...] = (
    PaperRow("OpenPifPaf", "pifpaf", (94.0, 95.0), 0.4, 0.3, 69.0),
    PaperRow("HigherHRNet", "higherhrnet", (87.0, 94.0), None, None, 729.0),
    PaperRow("Faster R-CNN + HRNet", "hrnet", (83.0, 90.0), 0.9, 0.7, 170.0),
    PaperRow("Encoder-decoder + DLT", "encdec", (12.0, 18.0), 3.2, 11.0, None),
)

PAPER_LABEL = "Published prototype (the paper's numbers on the paper's own synthetic data, not ours)"
