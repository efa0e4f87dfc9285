"""URDF of the crane and ladle, generated from the plant (shipped as urdf/ladle_crane.urdf).

One tree from a fixed bridge: the main chain (main trolley -> main hoist rope ->
joint 1 main hook -> joint 2 ladle trunnion -> ladle + hot metal) and the aux
chain (aux trolley -> aux hoist rope -> joint 4 aux hook -> joint 3 aux pin).
The loop aux pin <-> ladle is closed in code (a URDF is a tree), so ROS tools
show the same crane from ``twin/joint_states``. Hoist joints are rope lengths
(prismatic along -z); trolley joints are the trolleys' x positions.
All revolute joints turn about +y: positive angles lower the pouring lip (+x).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

from ladle_twin_ros.core.kinematics import aux_pin_offset
from ladle_twin_ros.core.link_poses import Quat, Vec3, axis_angle
from ladle_twin_ros.core.plant import Plant

MAIN_TROLLEY = "main_trolley"
MAIN_HOIST = "main_hoist"
AUX_TROLLEY = "aux_trolley"
AUX_HOIST = "aux_hoist"
# ASSUMED masses of the parts the paper does not give (trolley frames, rope blocks, pin link).
TROLLEY_MASS = 20000.0
BLOCK_MASS = 5000.0
PIN_MASS = 50.0
LADLE_OUTER_RADIUS_MARGIN = 0.3  # m of shell and refractory around the interior (ASSUMED)


@dataclass(frozen=True)
class LinkMass:
    mass: float
    com: tuple[float, float, float]  # in the link frame
    inertia: tuple[float, float, float]  # ixx, iyy, izz about the centre of mass


def _cylinder_inertia(mass: float, radius: float, length: float) -> tuple[float, float, float]:
    side = mass * (3.0 * radius * radius + length * length) / 12.0
    return side, side, 0.5 * mass * radius * radius


def ladle_shell_mass(plant: Plant) -> LinkMass:
    """Empty ladle: mass m_k at y_k on the axis; inertia of a thick cup (ASSUMED)."""
    lad = plant.ladle
    r = lad.top_radius + LADLE_OUTER_RADIUS_MARGIN
    h = lad.depth + LADLE_OUTER_RADIUS_MARGIN
    ixx, iyy, izz = _cylinder_inertia(lad.empty_mass, r, h)
    return LinkMass(lad.empty_mass, (0.0, 0.0, lad.empty_com_height - lad.trunnion_height), (ixx, iyy, izz))


def hm_link_mass(plant: Plant, mass: float, com_height: float) -> LinkMass:
    """Hot metal as a rigid body on the ladle axis (its weight is moved to the true
    centre of mass of the tilted liquid by the crane model)."""
    lad = plant.ladle
    radius = 0.5 * (lad.bottom_radius + lad.top_radius)
    ixx, iyy, izz = _cylinder_inertia(max(mass, 1.0), radius, lad.depth * 0.8)
    return LinkMass(max(mass, 1.0), (0.0, 0.0, com_height - lad.trunnion_height), (ixx, iyy, izz))


def aux_pin_in_ladle(plant: Plant) -> tuple[float, float, float]:
    """Aux pin position in the ladle link frame (origin on the trunnion axis)."""
    x, z = aux_pin_offset(0.0, plant)
    return float(x), 0.0, float(z)


def _inertial(m: LinkMass) -> str:
    x, y, z = m.com
    ixx, iyy, izz = m.inertia
    return (f'    <inertial><origin xyz="{x:.6g} {y:.6g} {z:.6g}"/><mass value="{m.mass:.6g}"/>'
            f'<inertia ixx="{ixx:.6g}" ixy="0" ixz="0" iyy="{iyy:.6g}" iyz="0" izz="{izz:.6g}"/>'
            "</inertial>\n")


_COLOURS = {"grey": "0.5 0.5 0.5 1", "blue": "0.2 0.3 0.8 1", "orange": "0.9 0.4 0.1 1",
            "shell": "0.9 0.4 0.1 0.45", "hot_metal": "1.0 0.75 0.1 1"}
HM_SURFACE = "hot_metal_surface"  # display only: a disc at the HM's free surface (its pose on /tf)
HM_SURFACE_THICKNESS = 0.04  # m


def _visual(shape: str, xyz: tuple[float, float, float], colour: str) -> str:
    x, y, z = xyz
    return (f'    <visual><origin xyz="{x:.6g} {y:.6g} {z:.6g}"/><geometry>{shape}</geometry>'
            f'<material name="{colour}"><color rgba="{_COLOURS[colour]}"/></material></visual>\n')


def _link(name: str, mass: LinkMass, visual: str = "") -> str:
    return f'  <link name="{name}">\n{_inertial(mass)}{visual}  </link>\n'


def _joint(name: str, kind: str, parent: str, child: str, xyz: tuple[float, float, float],
           axis: tuple[float, float, float] = (0.0, 1.0, 0.0)) -> str:
    x, y, z = xyz
    ax = f'<axis xyz="{axis[0]:g} {axis[1]:g} {axis[2]:g}"/>' if kind not in ("fixed", "floating") else ""
    limit = '<limit lower="-1000" upper="1000" effort="1e12" velocity="100"/>' if kind == "prismatic" else ""
    return (f'  <joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>'
            f'<origin xyz="{x:.6g} {y:.6g} {z:.6g}"/>{ax}{limit}</joint>\n')


def crane_urdf(plant: Plant, hm_mass: float | None = None, hm_com_height: float | None = None,
               display: bool = False, frame_prefix: str = "") -> str:
    """The URDF text. ``hm_mass``/``hm_com_height`` default to the charge standing upright.
    ``display`` (/robot_description, for a viewer): the shell see-through, and a disc at the
    HM's free surface on a floating joint, posed by the crane model
    (:func:`hm_surface_transform`); the physics model has neither. ``frame_prefix`` goes before
    every link name (not the joints': the joint states name them), so several cranes' links are
    frames of one TF tree (robot_state_publisher's frame_prefix)."""
    lad, crane, joints = plant.ladle, plant.crane, plant.joints
    j1, j2, j3, j4 = (j.name for j in joints)
    a, b = crane.main_hook_length, crane.aux_hook_length
    hm = plant.hm_mass if hm_mass is None else hm_mass
    z_hm = lad.empty_com_height if hm_com_height is None else hm_com_height
    tiny = LinkMass(1.0, (0.0, 0.0, 0.0), (1.0, 1.0, 1.0))
    trolley = LinkMass(TROLLEY_MASS, (0.0, 0.0, 0.0), (1e4, 1e4, 1e4))
    block = LinkMass(BLOCK_MASS, (0.0, 0.0, 0.0), (50.0, 50.0, 50.0))
    main_hook = LinkMass(crane.main_hook_mass, (0.0, 0.0, -a / 2),
                         _cylinder_inertia(crane.main_hook_mass, 0.3, a))
    aux_hook = LinkMass(crane.aux_hook_mass, (0.0, 0.0, -b / 2),
                        _cylinder_inertia(crane.aux_hook_mass, 0.2, b))
    pin = LinkMass(PIN_MASS, (0.0, 0.0, 0.0), (1.0, 1.0, 1.0))
    r_out = lad.top_radius + LADLE_OUTER_RADIUS_MARGIN
    grey, blue, orange = "grey", "blue", "orange"
    parts = [
        '<?xml version="1.0"?>\n',
        "<!-- Generated by ladle_twin_ros.core.crane_urdf from the plant config: do not edit. -->\n",
        '<robot name="ladle_crane">\n',
        _link("bridge", tiny),
        _joint(MAIN_TROLLEY, "prismatic", "bridge", "main_trolley_link", (0, 0, crane.boom_height),
               (1, 0, 0)),
        _link("main_trolley_link", trolley, _visual('<box size="3 6 1"/>', (0, 0, 0.5), grey)),
        _joint(MAIN_HOIST, "prismatic", "main_trolley_link", "main_block", (0, 0, 0), (0, 0, -1)),
        _link("main_block", block),
        _joint(j1, "continuous", "main_block", "main_hook", (0, 0, 0)),
        _link("main_hook", main_hook, _visual(f'<box size="0.4 5 {a:.6g}"/>', (0, 0, -a / 2), blue)),
        _joint(j2, "continuous", "main_hook", "ladle", (0, 0, -a)),
        _link("ladle", ladle_shell_mass(plant),
              _visual(f'<cylinder radius="{r_out:.6g}" length="{lad.depth:.6g}"/>',
                      (0, 0, lad.depth / 2 - lad.trunnion_height), "shell" if display else orange)),
        _joint("hot_metal_fixed", "fixed", "ladle", "hot_metal", (0, 0, 0)),
        _link("hot_metal", hm_link_mass(plant, hm, z_hm)),
        _joint(AUX_TROLLEY, "prismatic", "bridge", "aux_trolley_link", (0, 0, crane.boom_height),
               (1, 0, 0)),
        _link("aux_trolley_link", trolley, _visual('<box size="2 4 1"/>', (0, 0, 1.5), grey)),
        _joint(AUX_HOIST, "prismatic", "aux_trolley_link", "aux_block", (0, 0, 0), (0, 0, -1)),
        _link("aux_block", block),
        _joint(j4, "continuous", "aux_block", "aux_hook", (0, 0, 0)),
        _link("aux_hook", aux_hook, _visual(f'<box size="0.3 0.6 {b:.6g}"/>', (0, 0, -b / 2), blue)),
        _joint(j3, "continuous", "aux_hook", "aux_pin", (0, 0, -b)),
        _link("aux_pin", pin),
    ]
    if display:
        disc = f'<cylinder radius="{lad.top_radius:.6g}" length="{HM_SURFACE_THICKNESS:g}"/>'
        parts += [_joint(HM_SURFACE, "floating", "ladle", HM_SURFACE, (0, 0, 0)),
                  _link(HM_SURFACE, tiny, _visual(disc, (0, 0, 0), "hot_metal"))]
    parts.append("</robot>\n")
    return re.sub(r'(<link name="|link=")', rf"\g<1>{frame_prefix}", "".join(parts))


def hm_surface_transform(plant: Plant, tilt: float, level: float | None) -> tuple[Vec3, Quat]:
    """Where the display's HM disc sits in the ladle frame (origin on the trunnion axis): on the
    ladle's axis where the free surface u = cos(tilt) z - sin(tilt) x = level crosses it (within
    the interior), turned back by the tilt so it lies level in the world. ``level`` None: no
    HM, the disc on the bottom."""
    lad = plant.ladle
    c = math.cos(tilt)
    z = 0.0 if level is None or c <= 1e-6 else min(max(level / c, 0.0), lad.depth)
    return (0.0, 0.0, z - lad.trunnion_height), axis_angle((0.0, 1.0, 0.0), -tilt)
