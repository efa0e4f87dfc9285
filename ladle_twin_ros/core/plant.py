"""The plant's parameters (config/reference_plant.yaml) as typed, validated objects."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ladle_twin_ros.core.validation import InputError, in_range, non_negative, positive, yaml_mapping


@dataclass(frozen=True)
class JointSpec:
    """One load-end revolute joint (paper Table 1), SI units."""

    name: str
    outer_radius: float  # R', m
    inner_radius: float  # R, m
    length: float  # b, m
    static_mu: float
    dynamic_mu: float
    modulus: float  # effective E, Pa
    velocity_tolerance: float  # v_d, rad/s

    def __post_init__(self) -> None:
        positive(f"{self.name}.inner_radius", self.inner_radius)
        positive(f"{self.name}.length", self.length)
        positive(f"{self.name}.modulus", self.modulus)
        positive(f"{self.name}.velocity_tolerance", self.velocity_tolerance)
        non_negative(f"{self.name}.static_mu", self.static_mu)
        non_negative(f"{self.name}.dynamic_mu", self.dynamic_mu)
        if self.outer_radius <= self.inner_radius:
            raise InputError(
                f"{self.name}.outer_radius ({self.outer_radius}) must exceed "
                f"inner_radius ({self.inner_radius})"
            )


@dataclass(frozen=True)
class LadleSpec:
    """Ladle interior (frustum) and mass properties, in the ladle frame.

    Ladle frame: origin at the centre of the inner bottom, z up the ladle axis,
    x towards the pouring lip, y along the trunnion axis.
    """

    empty_mass: float  # m_k, kg
    bottom_radius: float  # m
    top_radius: float  # m
    depth: float  # m
    lip_radius: float  # R_lip, m
    trunnion_height: float  # h_trun, m
    empty_com_height: float  # y_k, m
    aux_pin_distance: float  # L, m
    aux_pin_angle: float  # beta, rad

    def __post_init__(self) -> None:
        for key in ("empty_mass", "bottom_radius", "top_radius", "depth", "lip_radius",
                    "trunnion_height", "aux_pin_distance"):
            positive(f"ladle.{key}", getattr(self, key))
        in_range("ladle.empty_com_height", self.empty_com_height, 0.0, self.depth)
        in_range("ladle.aux_pin_angle", self.aux_pin_angle, 0.0, math.pi)


@dataclass(frozen=True)
class CraneSpec:
    main_hook_mass: float  # kg, both main hooks
    aux_hook_mass: float  # kg
    drum_diameter: float  # m
    reeving: float
    boom_height: float
    main_rope_length: float
    main_hook_length: float
    aux_hook_length: float
    aux_trolley_offset: float
    max_hoist_rpm: float
    max_trolley_speed: float
    min_rope_length: float
    max_rope_length: float
    min_tilt: float  # rad
    max_tilt: float  # rad
    max_tilt_rate: float = math.radians(3.0)  # rad/s a pour may tilt the ladle at (a planned one)

    def __post_init__(self) -> None:
        for key in ("main_hook_mass", "aux_hook_mass"):
            non_negative(f"crane.{key}", getattr(self, key))
        for key in ("drum_diameter", "reeving", "max_hoist_rpm", "max_trolley_speed",
                    "min_rope_length", "main_hook_length", "aux_hook_length", "max_tilt_rate"):
            positive(f"crane.{key}", getattr(self, key))
        if not self.min_rope_length < self.max_rope_length:
            raise InputError("crane.limits: min_rope_length must be < max_rope_length")
        if not self.min_tilt < self.max_tilt:
            raise InputError("crane.limits: min_tilt_deg must be < max_tilt_deg")

    def rope_speed(self, drum_rpm: float) -> float:
        """Hook speed (m/s, + = up) from drum speed: rpm / 60 * pi * D / reeving."""
        return drum_rpm / 60.0 * math.pi * self.drum_diameter / self.reeving

    def drum_rpm(self, rope_speed: float) -> float:
        """Inverse of :meth:`rope_speed`."""
        return rope_speed * 60.0 * self.reeving / (math.pi * self.drum_diameter)


@dataclass(frozen=True)
class ChargeLimits:
    """Thresholds of the charge lifecycle (:mod:`ladle_twin_ros.core.charges`), the plant config's
    ``charges:`` section; the defaults work for the reference plant. ``weigh_window`` is the flow
    node's parameter (:func:`~ladle_twin_ros.core.charges.charge_limits`)."""

    ladle_present: float = 0.5  # of the empty ladle's mass on the hooks: a ladle is hooked
    upright_tilt: float = math.radians(5.0)  # rad: below it the ladle is upright
    weigh_window: float = 5.0  # s of upright, steady load cells whose median is the charge
    pour_drop: float = 0.02  # of the charge: the HM fell that much, the pour began
    new_ladle_rise: float = 0.2  # of the ladle's capacity: a rise that only a new ladle explains
    max_gap: float = 10.0  # s without load cells during a charge: it is flagged
    weigh_spread: float = 0.03  # of the capacity: a weighing window spread wider (10-90 %) is no steady ladle

    def __post_init__(self) -> None:
        for name in ("ladle_present", "upright_tilt", "weigh_window", "pour_drop",
                     "new_ladle_rise", "max_gap", "weigh_spread"):
            positive(name, getattr(self, name))
        if not self.ladle_present < 1.0:
            raise InputError(f"ladle_present must be < 1 (of the empty ladle's mass), "
                             f"got {self.ladle_present!r}")


@dataclass(frozen=True)
class Plant:
    gravity: float
    hm_density: float
    hm_mass: float  # initial charge, kg
    flow_resistance_coefficient: float
    ladle: LadleSpec
    crane: CraneSpec
    joints: tuple[JointSpec, ...]
    assumed: tuple[str, ...]
    charge_limits: ChargeLimits = ChargeLimits()

    def __post_init__(self) -> None:
        positive("physics.gravity", self.gravity)
        positive("physics.hm_density", self.hm_density)
        non_negative("charge.hm_mass", self.hm_mass)
        if len(self.joints) != 4:
            raise InputError(
                f"joints: the model has 4 friction joints, config gives {len(self.joints)}"
            )


def _get(tree: dict[str, Any], dotted: str) -> Any:
    node: Any = tree
    for key in dotted.split("."):
        if not isinstance(node, dict) or key not in node:
            raise InputError(f"plant config: missing key '{dotted}'")
        node = node[key]
    return node


def _has(tree: dict[str, Any], dotted: str) -> bool:
    node: Any = tree
    for key in dotted.split("."):
        if not isinstance(node, dict) or key not in node:
            return False
        node = node[key]
    return True


def _num(tree: dict[str, Any], dotted: str) -> float:
    value = _get(tree, dotted)
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise InputError(f"plant config: '{dotted}' must be a number, got {value!r}")
    return float(value)


def plant_from_dict(tree: dict[str, Any]) -> Plant:
    """Build and validate a :class:`Plant` from the YAML tree of reference_plant.yaml."""
    j = _get(tree, "joints")
    keys = ("names", "outer_radius_mm", "inner_radius_mm", "length_mm", "static_mu",
            "dynamic_mu", "effective_modulus_gpa", "velocity_tolerance")
    lengths = {k: len(_get(tree, f"joints.{k}")) for k in keys}
    if len(set(lengths.values())) != 1:
        raise InputError(f"plant config: joints.* lists differ in length: {lengths}")
    joints = tuple(
        JointSpec(
            name=str(j["names"][i]),
            outer_radius=float(j["outer_radius_mm"][i]) * 1e-3,
            inner_radius=float(j["inner_radius_mm"][i]) * 1e-3,
            length=float(j["length_mm"][i]) * 1e-3,
            static_mu=float(j["static_mu"][i]),
            dynamic_mu=float(j["dynamic_mu"][i]),
            modulus=float(j["effective_modulus_gpa"][i]) * 1e9,
            velocity_tolerance=float(j["velocity_tolerance"][i]),
        )
        for i in range(lengths["names"])
    )
    ladle = LadleSpec(
        empty_mass=_num(tree, "ladle.empty_mass"),
        bottom_radius=_num(tree, "ladle.interior.bottom_radius"),
        top_radius=_num(tree, "ladle.interior.top_radius"),
        depth=_num(tree, "ladle.interior.depth"),
        lip_radius=_num(tree, "ladle.lip_radius"),
        trunnion_height=_num(tree, "ladle.trunnion_height"),
        empty_com_height=_num(tree, "ladle.empty_com_height"),
        aux_pin_distance=_num(tree, "ladle.aux_pin_distance"),
        aux_pin_angle=math.radians(_num(tree, "ladle.aux_pin_angle_deg")),
    )
    crane = CraneSpec(
        main_hook_mass=_num(tree, "crane.main_hook_mass"),
        aux_hook_mass=_num(tree, "crane.aux_hook_mass"),
        drum_diameter=_num(tree, "crane.drum_diameter"),
        reeving=_num(tree, "crane.reeving"),
        boom_height=_num(tree, "crane.geometry.boom_height"),
        main_rope_length=_num(tree, "crane.geometry.main_rope_length"),
        main_hook_length=_num(tree, "crane.geometry.main_hook_length"),
        aux_hook_length=_num(tree, "crane.geometry.aux_hook_length"),
        aux_trolley_offset=_num(tree, "crane.geometry.aux_trolley_offset"),
        max_hoist_rpm=_num(tree, "crane.limits.max_hoist_rpm"),
        max_trolley_speed=_num(tree, "crane.limits.max_trolley_speed"),
        min_rope_length=_num(tree, "crane.limits.min_rope_length"),
        max_rope_length=_num(tree, "crane.limits.max_rope_length"),
        min_tilt=math.radians(_num(tree, "crane.limits.min_tilt_deg")),
        max_tilt=math.radians(_num(tree, "crane.limits.max_tilt_deg")),
        max_tilt_rate=math.radians(_num(tree, "crane.limits.max_tilt_rate_deg_s")
                                   if _has(tree, "crane.limits.max_tilt_rate_deg_s") else 3.0),
    )
    return Plant(
        gravity=_num(tree, "physics.gravity"),
        hm_density=_num(tree, "physics.hm_density"),
        hm_mass=_num(tree, "charge.hm_mass"),
        flow_resistance_coefficient=_num(tree, "charge.flow_resistance_coefficient"),
        ladle=ladle,
        crane=crane,
        joints=joints,
        assumed=tuple(str(a) for a in tree.get("assumed", [])),
        charge_limits=_charge_limits(tree.get("charges") or {}),
    )


# the plant config's charges: keys -> ChargeLimits fields (in the units the file gives)
_CHARGE_KEYS = {"ladle_present": "ladle_present", "upright_tilt_deg": "upright_tilt",
                "pour_drop": "pour_drop", "new_ladle_rise": "new_ladle_rise", "max_input_gap": "max_gap",
                "weigh_spread": "weigh_spread"}


def _charge_limits(section: Any) -> ChargeLimits:
    """The optional ``charges:`` section; what it leaves out keeps the default."""
    if not isinstance(section, dict):
        raise InputError(f"plant config: 'charges' must be a mapping, got {section!r}")
    unknown = sorted(set(section) - set(_CHARGE_KEYS))
    if unknown:
        raise InputError(f"plant config: charges has no key {', '.join(map(repr, unknown))} "
                         f"(it has: {', '.join(_CHARGE_KEYS)})")
    values = {_CHARGE_KEYS[k]: _num({"charges": section}, f"charges.{k}") for k in section}
    if "upright_tilt" in values:
        values["upright_tilt"] = math.radians(values["upright_tilt"])
    try:
        return ChargeLimits(**values)
    except InputError as exc:
        raise InputError(f"plant config: charges: {exc}") from None


def load_plant(path: Path | None = None) -> Plant:
    """Load the plant file; the shipped reference plant when ``path`` is None."""
    if path is None:
        from ladle_twin_ros.resources import config_path  # noqa: PLC0415 - avoid import cycle

        path = config_path("reference_plant.yaml")
    tree = yaml_mapping(Path(path), "plant config")
    return plant_from_dict(tree)
