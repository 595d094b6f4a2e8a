"""The MH-60-like helicopter, built around its keypoint file (assets/aircraft/mh60.json).

Keypoints are vertices: nose apex, the cockpit glass's widest ring top (canopy), engine end-cap
centres (lex = intakes, nozzle = exhausts), main-rotor blade root and tip points (wing_fold,
wingtip), stabilator corners, the tail pylon's top corner and the tail-rotor hub's outer cap centre
(fin tips), wheel contact points (tail wheel = nose_gear). Folding turns the blades about the
vertical hinges given in the file (``fold_hinges``).
"""

from __future__ import annotations

import numpy as np

from patriot.assets import AircraftModel, load_aircraft
from patriot.synth.meshes.common import DARK_METAL, GEAR, digits_on_plate, fold_about_axis, wheel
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
)

_FUSELAGE = [
    (7.1, 0.45, 1.35, 0.45),
    (6.3, 0.85, 1.50, 0.80),
    (5.0, 1.00, 1.55, 0.95),
    (2.0, 1.05, 1.55, 1.00),
    (-1.5, 1.00, 1.60, 0.95),
    (-2.8, 0.60, 2.00, 0.55),
    (-5.5, 0.35, 2.30, 0.33),
    (-7.6, 0.25, 2.45, 0.25),
]
_COCKPIT = [(6.6, 0.60, 1.90, 0.45), (5.0, 0.85, 2.00, 0.55), (4.0, 0.80, 2.00, 0.45)]
_EY, _EZ = np.array([0.0, 1.0, 0.0]), np.array([0.0, 0.0, 1.0])
BLADE = (0.12, 0.12, 0.13)


def _blade(root: np.ndarray, tip: np.ndarray, chord: float) -> np.ndarray:
    """Corners (6, 3) of a flat blade from ``root`` to ``tip`` (both corners of it), chord across."""
    along = (tip - root) / np.linalg.norm(tip - root)
    across = np.cross(_EZ, along)
    across /= np.linalg.norm(across)
    half = across * chord / 2
    return np.array(
        [
            root,
            root + 0.2 * along + half,
            tip - 0.15 * along + half,
            tip,
            tip - 0.15 * along - half,
            root + 0.2 * along - half,
        ]
    )


def _turn(corners: np.ndarray, hinge: dict, tip_target: np.ndarray | None, lift: float = 0.0) -> np.ndarray:
    turned = fold_about_axis(corners, hinge["point"], hinge["axis"], np.radians(hinge["angle_deg"]))
    if tip_target is not None:
        turned[3] = tip_target
    return np.add(turned, (0.0, 0.0, lift))


def mh60_mesh(
    wings: str = "spread", model: AircraftModel | None = None, side_number: str | None = None
) -> Mesh:
    """The MH-60-like mesh in its model frame, blades spread (+ pattern) or folded aft."""
    model = model or load_aircraft("mh60")
    kp = {name: model.points_spread[i] for i, name in enumerate(model.keypoint_names)}
    folded = {name: model.points_folded[i] for i, name in enumerate(model.keypoint_names)}
    hinges = model.raw["fold_hinges"]
    grey = (1.0, 1.0, 1.0)
    tube = [ring((x, 0.0, zc), _EY, _EZ, (w, h), 24) for x, w, zc, h in _FUSELAGE]
    cockpit = [ring((x, 0.0, zc), _EY, _EZ, (w, h), 16) for x, w, zc, h in _COCKPIT]
    parts = [
        loft(tube, grey, PAINT, start_apex=kp["nose"], cap_end=True),
        loft(cockpit, (0.1, 0.12, 0.14), GLASS, start_apex=(7.1, 0, 1.7), end_apex=(3.5, 0, 2.3)),
        box((0.35, 0.0, 2.7), (4.3, 1.2, 0.5), grey, PAINT),  # engine deck
        cylinder((1.7, 0, 2.9), (1.7, 0, 4.3), 0.2, DARK_METAL, PLAIN, 12),  # mast
        cylinder((1.7, 0, 4.3), (1.7, 0, 4.75), 0.45, DARK_METAL, PLAIN, 16),  # rotor head
    ]
    hub = np.array([1.7, 0.0, 4.45])
    blades = {
        "left": _blade(kp["wing_fold_left"], kp["wingtip_left"], 0.53),
        "right": _blade(kp["wing_fold_right"], kp["wingtip_right"], 0.53),
        "front": _blade(np.add(hub, (0.9, 0, 0)), np.add(hub, (8.2, 0, -0.05)), 0.53),
        "rear": _blade(hub - (0.9, 0, 0), hub - (8.2, 0, 0.05), 0.53),
    }
    if wings == "folded":
        blades["left"] = _turn(blades["left"], hinges["blade_left"], folded["wingtip_left"])
        blades["right"] = _turn(blades["right"], hinges["blade_right"], folded["wingtip_right"])
        blades["front"] = _turn(blades["front"], hinges["blade_front"], None, lift=0.35)
    for corners in blades.values():
        parts.append(plate(corners, 0.08, BLADE, PLAIN))
    for side in (1.0, -1.0):
        name = "left" if side > 0 else "right"
        parts.append(cylinder(kp[f"lex_{name}"], kp[f"nozzle_{name}"], 0.32, grey, PAINT, 16))
        stab = kp[f"stab_tip_{name}"]
        s = np.array([1.0, side, 1.0])
        parts.append(
            plate(
                [
                    s * (-7.0, 0.1, stab[2]),
                    stab,
                    s * (-7.9, stab[1] * side, stab[2]),
                    s * (-7.9, 0.1, stab[2]),
                ],
                0.08,
                grey,
            )
        )
        gear = kp[f"main_gear_{name}"]
        parts.append(wheel(gear, radius=0.3, width=0.22))
        parts.append(cylinder(np.add(gear, (0, 0, 0.3)), s * (4.1, 0.9, 0.7), 0.07, GEAR, PLAIN, 8))
    pylon = np.array([(-6.9, 0, 2.4), (-7.9, 0, 4.2), kp["fin_tip_left"], (-8.2, 0, 1.95), (-7.4, 0, 1.95)])
    parts.append(plate(pylon, 0.3, grey))
    if side_number:
        parts.append(digits_on_plate(side_number, pylon, 0.3, height=0.35))
    # tail rotor on the starboard side of the pylon; the hub's outer cap centre is fin_tip_right
    rotor_hub = kp["fin_tip_right"]
    parts.append(cylinder(np.add(rotor_hub, (0, 0.4, 0)), rotor_hub, 0.15, DARK_METAL, PLAIN, 12))
    centre = np.add(rotor_hub, (0, 0.1, 0))
    for direction in ((1, 0, 0), (-1, 0, 0), (0, 0, 1), (0, 0, -1)):
        d = np.array(direction, dtype=float)
        across = np.cross(d, _EY) * 0.12
        corners = [
            centre + 0.2 * d + across,
            centre + 1.68 * d + across,
            centre + 1.68 * d - across,
            centre + 0.2 * d - across,
        ]
        parts.append(plate(corners, 0.04, BLADE, PLAIN))
    tail_wheel = kp["nose_gear"]
    parts.append(wheel(tail_wheel, radius=0.2, width=0.15))
    parts.append(
        cylinder(np.add(tail_wheel, (0, 0, 0.2)), np.add(tail_wheel, (0.1, 0, 2.1)), 0.06, GEAR, PLAIN, 8)
    )
    return concat(parts)
