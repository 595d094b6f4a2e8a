"""The E-2-like turboprop, built around its keypoint file (assets/aircraft/e2.json).

Keypoints are vertices: nose apex, the canopy's widest ring top, spinner apexes (lex), wing, tailplane
and fin plate corners, nacelle end-cap centres (nozzle), wheel contact points. Folding turns each
outer wing panel about the skewed hinge given in the file (``fold_hinges``).
"""

from __future__ import annotations

import numpy as np

from patriot.assets import AircraftModel, load_aircraft
from patriot.synth.meshes.common import DARK_METAL, GEAR, fold_about_axis, painted_digits, wheel
from patriot.synth.meshes.primitives import (
    GLASS,
    PAINT,
    PLAIN,
    Mesh,
    box,
    concat,
    cylinder,
    loft,
    plate,
    ring,
    triangles,
)

_FUSELAGE = [
    (8.3, 0.35, 1.80, 0.40),
    (7.3, 0.80, 1.95, 0.85),
    (6.0, 1.10, 2.00, 1.05),
    (4.0, 1.20, 2.00, 1.15),
    (0.0, 1.20, 2.00, 1.15),
    (-3.0, 1.05, 2.10, 1.00),
    (-5.5, 0.60, 2.40, 0.55),
    (-7.8, 0.25, 2.70, 0.25),
]
_CANOPY = [(7.0, 0.55, 2.55, 0.35), (6.0, 0.80, 2.65, 0.50), (4.8, 0.70, 2.70, 0.35)]
_EX, _EY, _EZ = np.eye(3)


def _nacelle(y: float, spinner_tip: np.ndarray, nozzle: np.ndarray) -> list[Mesh]:
    stations = [
        (4.0, 0.30, 2.70),
        (3.6, 0.55, 2.70),
        (1.0, 0.60, 2.70),
        (-1.5, 0.50, 2.68),
        (-3.5, 0.25, nozzle[2]),
    ]
    rings = [ring((x, y, zc), _EY, _EZ, (r, r), 16) for x, r, zc in stations]
    parts = [loft(rings, (1.0, 1.0, 1.0), PAINT, cap_end=True)]
    # the spinner cone: apex is the lex keypoint, base the nacelle's first ring
    base = rings[0]
    fan = np.stack([np.repeat(spinner_tip[None], len(base), 0), base, np.roll(base, -1, axis=0)], axis=1)
    parts.append(triangles(fan, DARK_METAL, PLAIN))
    # four-bladed propeller, parked in an X
    hub = np.array([3.95, y, 2.70])
    for angle in np.radians([45.0, 135.0, 225.0, 315.0]):
        radial = np.cos(angle) * _EY + np.sin(angle) * _EZ
        corners = [
            hub + 0.35 * radial + 0.16 * _EX,
            hub + 2.05 * radial + 0.08 * _EX,
            hub + 2.05 * radial - 0.08 * _EX,
            hub + 0.35 * radial - 0.16 * _EX,
        ]
        parts.append(plate(corners, 0.05, (0.08, 0.08, 0.08), PLAIN))
    return parts


def e2_mesh(
    wings: str = "spread", model: AircraftModel | None = None, side_number: str | None = None
) -> Mesh:
    """The E-2-like mesh in its model frame, wings spread or folded."""
    model = model or load_aircraft("e2")
    kp = {name: model.points_spread[i] for i, name in enumerate(model.keypoint_names)}
    folded = {name: model.points_folded[i] for i, name in enumerate(model.keypoint_names)}
    hinges = model.raw["fold_hinges"]
    white = (1.0, 1.0, 1.0)
    tube = [ring((x, 0.0, zc), _EY, _EZ, (w, h), 24) for x, w, zc, h in _FUSELAGE]
    canopy = [ring((x, 0.0, zc), _EY, _EZ, (w, h), 16) for x, w, zc, h in _CANOPY]
    parts = [
        loft(tube, white, PAINT, start_apex=kp["nose"], cap_end=True),
        loft(canopy, (0.1, 0.12, 0.14), GLASS, start_apex=(7.6, 0, 2.45), end_apex=(4.2, 0, 2.9)),
        plate([(1.6, -1.0, 3.2), (1.6, 1.0, 3.2), (-1.7, 1.0, 3.2), (-1.7, -1.0, 3.2)], 0.3, white),
        # rotodome on two pylons
        cylinder((-1.6, 0, 4.52), (-1.6, 0, 5.28), 3.65, (0.92, 0.92, 0.92), PAINT, segments=40),
        cylinder((-1.6, 0, 4.78), (-1.6, 0, 5.02), 3.67, (0.25, 0.25, 0.27), PLAIN, segments=40),
        box((-0.4, 0.0, 3.85), (0.7, 0.25, 1.4), white, PAINT),
        box((-2.8, 0.0, 3.85), (0.7, 0.25, 1.4), white, PAINT),
    ]
    for side in (1.0, -1.0):
        name = "left" if side > 0 else "right"
        s = np.array([1.0, side, 1.0])
        fold, tip = kp[f"wing_fold_{name}"], kp[f"wingtip_{name}"]
        parts.append(
            plate([s * (1.6, 1.0, 3.2), fold, s * (-1.55, 4.8, 3.2), s * (-1.7, 1.0, 3.2)], 0.3, white)
        )
        outer = np.array([fold, tip, s * (-0.6, 12.3, tip[2]), s * (-1.55, 4.8, fold[2])])
        if wings == "folded":
            hinge = hinges[f"wing_{name}"]
            outer = fold_about_axis(
                outer,
                hinge["point"],
                hinge["axis"],
                np.radians(hinge["angle_deg"]),
                1,
                folded[f"wingtip_{name}"],
            )
        parts.append(plate(outer, 0.2, white))
        parts += _nacelle(3.2 * side, kp[f"lex_{name}"], kp[f"nozzle_{name}"])
        stab = kp[f"stab_tip_{name}"]
        parts.append(
            plate(
                [s * (-5.8, 0.3, 2.75), stab, s * (-7.6, stab[1] * side, stab[2]), s * (-7.4, 0.3, 2.75)],
                0.12,
                white,
            )
        )
        fin = kp[f"fin_tip_{name}"]
        fin_y = fin[1] * side
        outer_fin = [s * (-6.0, fin_y, 2.4), fin, s * (-8.8, fin_y, fin[2]), s * (-8.2, fin_y, 2.4)]
        parts.append(plate(outer_fin, 0.12, white))
        parts.append(
            plate(
                [s * (-6.2, 1.3, 2.9), s * (-7.0, 1.3, 5.0), s * (-8.2, 1.3, 5.0), s * (-7.9, 1.3, 2.9)],
                0.1,
                white,
            )
        )
        gear = kp[f"main_gear_{name}"]
        parts.append(wheel(gear, radius=0.45, width=0.3))
        parts.append(cylinder(np.add(gear, (0, 0, 0.45)), np.add(gear, (0.1, 0, 2.3)), 0.1, GEAR, PLAIN, 8))
        if side_number:
            parts.append(
                painted_digits(side_number, (7.0, side * 0.86, 2.0), (0.3, side, 0.0), (0, 0, 1), height=0.45)
            )
    nose_gear = kp["nose_gear"]
    parts.append(wheel(nose_gear, radius=0.35, width=0.25))
    parts.append(
        cylinder(np.add(nose_gear, (0, 0, 0.35)), np.add(nose_gear, (0, 0, 1.1)), 0.08, GEAR, PLAIN, 8)
    )
    return concat(parts)
