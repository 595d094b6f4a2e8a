"""The F/A-18-like strike fighter, built around its keypoint file (assets/aircraft/fa18.json).

Every keypoint is a vertex of the mesh: the nose is the fuselage's apex, the canopy keypoint the top
of the canopy's widest ring, LEX, wing, stabilator and fin keypoints are corners of the plates' mid
planes, nozzle keypoints the centres of the nozzle end caps, gear keypoints the wheels' contact
points. Folded wings turn the outer panels about the fold line (along x through the fold keypoint)
until the wingtip meets its folded keypoint.
"""

from __future__ import annotations

import numpy as np

from patriot.assets import AircraftModel, load_aircraft
from patriot.synth.meshes.common import DARK_METAL, GEAR, digits_on_plate, fold_about_x, painted_digits, wheel
from patriot.synth.meshes.primitives import GLASS, PAINT, PLAIN, Mesh, concat, cylinder, loft, plate, ring

# Fuselage stations: x, half-width, centre height, half-height (metres).
_FUSELAGE = [
    (8.0, 0.17, 1.56, 0.17),
    (7.2, 0.38, 1.60, 0.38),
    (6.2, 0.55, 1.67, 0.56),
    (5.0, 0.66, 1.76, 0.65),
    (4.1, 0.70, 1.82, 0.68),
    (3.0, 0.78, 1.84, 0.70),
    (2.0, 0.92, 1.78, 0.72),
    (0.0, 1.06, 1.70, 0.72),
    (-3.0, 1.10, 1.65, 0.66),
    (-5.0, 1.10, 1.60, 0.60),
    (-7.0, 1.04, 1.46, 0.50),
    (-7.8, 0.95, 1.36, 0.42),
]
# Canopy stations: x, half-width, centre height, half-height; its widest ring's top is the keypoint.
_CANOPY = [(5.3, 0.33, 2.40, 0.38), (4.1, 0.46, 2.55, 0.50), (3.1, 0.40, 2.52, 0.38)]

_EY, _EZ = np.array([0.0, 1.0, 0.0]), np.array([0.0, 0.0, 1.0])


def _tube(stations: list[tuple[float, float, float, float]], segments: int) -> list[np.ndarray]:
    return [ring((x, 0.0, zc), _EY, _EZ, (w, h), segments) for x, w, zc, h in stations]


def fa18_mesh(
    wings: str = "spread", model: AircraftModel | None = None, side_number: str | None = None
) -> Mesh:
    """The F/A-18-like mesh in its model frame (+x nose, +y left wing, +z up), wings spread or folded."""
    model = model or load_aircraft("fa18")
    kp = {name: model.points_spread[i] for i, name in enumerate(model.keypoint_names)}
    folded = {name: model.points_folded[i] for i, name in enumerate(model.keypoint_names)}
    grey = (1.0, 1.0, 1.0)
    parts = [
        # radome (a little darker) from the nose apex to the second station, then the fuselage
        loft(_tube(_FUSELAGE[:2], 20), (0.82, 0.82, 0.82), PAINT, start_apex=kp["nose"]),
        loft(_tube(_FUSELAGE[1:], 20), grey, PAINT, cap_end=True),
        loft(
            _tube(_CANOPY, 16), (0.10, 0.12, 0.14), GLASS, start_apex=(6.1, 0, 2.3), end_apex=(2.2, 0, 2.48)
        ),
    ]
    for side in (1.0, -1.0):
        name = "left" if side > 0 else "right"
        s = np.array([1.0, side, 1.0])
        lex = kp[f"lex_{name}"]
        fold, tip = kp[f"wing_fold_{name}"], kp[f"wingtip_{name}"]
        stab, fin = kp[f"stab_tip_{name}"], kp[f"fin_tip_{name}"]
        parts.append(
            plate(
                [s * (6.4, 0.45, lex[2]), lex, s * (1.0, 1.40, lex[2]), s * (1.0, 0.60, lex[2])], 0.08, grey
            )
        )
        # intake under the LEX
        parts.append(
            cylinder(s * (2.2, 0.98, 1.35), s * (-1.0, 0.98, 1.45), 0.34, (0.9, 0.9, 0.9), PAINT, 12)
        )
        parts.append(
            cylinder(s * (2.25, 0.98, 1.35), s * (2.21, 0.98, 1.35), 0.27, (0.05, 0.05, 0.05), PLAIN, 12)
        )
        root_z = fold[2]
        inner = [s * (1.3, 1.0, root_z), fold, s * (-2.9, fold[1] * side, root_z), s * (-3.9, 1.0, root_z)]
        parts.append(plate(inner, 0.14, grey))
        outer = np.array([fold, tip, s * (-2.7, tip[1] * side, tip[2]), s * (-2.9, fold[1] * side, fold[2])])
        if wings == "folded":
            outer = fold_about_x(outer, hinge=fold, tip_index=1, tip_target=folded[f"wingtip_{name}"])
        parts.append(plate(outer, 0.10, grey))
        parts.append(
            plate(
                [
                    s * (-6.4, 0.9, stab[2]),
                    stab,
                    s * (-8.35, stab[1] * side, stab[2]),
                    s * (-8.5, 0.9, stab[2]),
                ],
                0.08,
                grey,
            )
        )
        # canted fin: root buried in the fuselage, its tip leading-edge corner is the keypoint
        fin_plate = [
            s * (-4.4, 0.8814, 1.7),
            fin,
            s * (-7.85, fin[1] * side, fin[2]),
            s * (-7.9, 0.8814, 1.7),
        ]
        parts.append(plate(fin_plate, 0.08, grey))
        if side_number:
            parts.append(digits_on_plate(side_number, np.array(fin_plate), 0.08, height=0.55))
        # nozzle: a short tapering cylinder whose end-cap centre is the keypoint
        nozzle = kp[f"nozzle_{name}"]
        parts.append(
            cylinder(np.add(nozzle, (1.25, 0, 0)), nozzle, 0.46, DARK_METAL, PLAIN, 16, radius_end=0.40)
        )
        # main gear: wheel contact point is the keypoint; strut up into the fuselage
        gear = kp[f"main_gear_{name}"]
        parts.append(wheel(gear, radius=0.40, width=0.30))
        parts.append(cylinder(np.add(gear, (0, 0, 0.40)), s * (-1.45, 1.0, 1.45), 0.09, GEAR, PLAIN, 8))
    nose_gear = kp["nose_gear"]
    parts.append(wheel(nose_gear, radius=0.30, width=0.20))
    parts.append(
        cylinder(np.add(nose_gear, (0, 0, 0.30)), np.add(nose_gear, (0.05, 0, 1.2)), 0.07, GEAR, PLAIN, 8)
    )
    if side_number:
        for side in (1.0, -1.0):
            center, normal = (6.0, side * 0.60, 1.72), (0.12, side, 0.0)
            parts.append(painted_digits(side_number, center, normal, (0, 0, 1), height=0.4))
    return concat(parts)
