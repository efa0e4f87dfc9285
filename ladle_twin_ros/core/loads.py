"""Joint normal forces from the ladle's tilt and the hot metal it holds (Eq. 5-10).

The ladle is a type-2 lever (paper Fig. 5): it hangs from the main hooks on its
trunnions (the fulcrum) and the aux hook lifts the aux pin at distance L and
angle beta (from the downward vertical, on the side opposite the lip). The aux
rope is taken vertical, as in Eq. 8.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ladle_twin_ros.core.kinematics import aux_pin_offset
from ladle_twin_ros.core.ladle_geometry import LadleGeometry
from ladle_twin_ros.core.plant import Plant
from ladle_twin_ros.core.validation import InputError, finite, non_negative

TILT_GRID = 45  # intervals of the tilt range the aux hook's load is bracketed on (2 deg each)


@dataclass(frozen=True)
class JointLoads:
    """Forces in N; moments in N m about the trunnion axis."""

    tilt: float  # theta, rad
    hm_volume: float  # V, m^3
    liquid_com_x: float  # x_l, m (ladle frame, towards the lip)
    liquid_com_z: float  # y_l, m above the inner bottom
    moment_hm: float  # Eq. 6
    moment_ladle: float  # Eq. 7
    aux_hook_force: float  # F_Aux, Eq. 8 (negative: the ladle would tip back, aux rope slack)
    main_hook_force: float  # F_M per main hook, Eq. 9
    boom_force: float  # F_MBoom per main hook, Eq. 10
    aux_block_force: float  # joint 4: F_Aux plus the aux hook weight

    @property
    def aux_rope_slack(self) -> bool:
        return self.aux_hook_force < 0.0

    @property
    def joint_normal_forces(self) -> tuple[float, float, float, float]:
        """Normal forces of joints 1..4 (main hook-boom, trunnion, aux pin, aux block).

        A slack aux rope carries nothing, so joints 3-4 see no pull from the
        ladle then and the main hooks carry the whole load.
        """
        aux = max(self.aux_hook_force, 0.0)
        slack_shift = (aux - self.aux_hook_force) / 2.0
        return (
            self.boom_force - slack_shift,
            self.main_hook_force - slack_shift,
            aux,
            self.aux_block_force - self.aux_hook_force + aux,
        )


class LoadModel:
    """Evaluates Eq. 5-10 for a plant, with the liquid's centre of mass from the geometry."""

    def __init__(self, plant: Plant, geometry: LadleGeometry | None = None) -> None:
        self.plant = plant
        self.geometry = geometry or LadleGeometry(plant.ladle)

    def loads(self, tilt: float, hm_volume: float) -> JointLoads:
        tilt = finite("tilt", tilt)
        hm_volume = non_negative("hm_volume", hm_volume)
        p, lad = self.plant, self.plant.ladle
        lo, hi = p.crane.min_tilt, p.crane.max_tilt
        if not lo <= tilt <= hi:
            raise InputError(
                f"tilt={math.degrees(tilt):.2f} deg is outside the model's range "
                f"[{math.degrees(lo):.1f}, {math.degrees(hi):.1f}] deg"
            )
        g = p.gravity
        liquid = self.geometry.liquid(tilt, hm_volume)
        s, c = math.sin(tilt), math.cos(tilt)
        h_trun = lad.trunnion_height
        # Eq. 6 (the paper's F_HM; its text swaps the names of Eq. 6 and Eq. 7).
        moment_hm = p.hm_density * g * hm_volume * ((h_trun - liquid.com_z) * s - liquid.com_x * c)
        # Eq. 7
        moment_ladle = lad.empty_mass * g * (h_trun - lad.empty_com_height) * s
        # Eq. 5, Eq. 8
        moment = moment_hm + moment_ladle
        arm = -float(aux_pin_offset(tilt, p)[0])  # the aux pin's lever about the trunnion
        if arm <= 1e-9:
            raise InputError(f"tilt={math.degrees(tilt):.2f} deg puts the aux pin above the trunnion")
        aux = moment / arm
        # Eq. 9, Eq. 10: two main hooks share the load; M_M is one hook's mass.
        hm_mass = p.hm_density * hm_volume
        per_hook = g * (lad.empty_mass + hm_mass) / 2.0 - aux / 2.0
        boom = per_hook + g * p.crane.main_hook_mass / 2.0
        return JointLoads(
            tilt=tilt,
            hm_volume=hm_volume,
            liquid_com_x=liquid.com_x,
            liquid_com_z=liquid.com_z,
            moment_hm=moment_hm,
            moment_ladle=moment_ladle,
            aux_hook_force=aux,
            main_hook_force=per_hook,
            boom_force=boom,
            aux_block_force=aux + g * p.crane.aux_hook_mass,
        )

    def tilt_for_aux_load(self, hm_volume: float, aux_ladle_kg: float) -> float | None:
        """Eq. 8 inverted: the tilt (rad) at which the ladle, holding ``hm_volume``, hangs
        ``aux_ladle_kg`` on the aux hook (its load cell less the hook's own mass). The aux hook
        carries the ladle's moment about the trunnion, which rises with the tilt (about 2.7 t a
        degree near upright at full charge): so the hooks' split tells the tilt of a ladle the
        twin did not see tilted. 0 for no pull (upright, or the rope slack); None beyond what
        any tilt of the model's range gives."""
        hm_volume = non_negative("hm_volume", hm_volume)
        pull = finite("aux_ladle_kg", aux_ladle_kg) * self.plant.gravity
        if pull <= 0.0:
            return 0.0
        lo, hi = 0.0, self.plant.crane.max_tilt
        grid = [lo + (hi - lo) * k / TILT_GRID for k in range(TILT_GRID + 1)]
        forces = [self.loads(t, hm_volume).aux_hook_force for t in grid]
        for k in range(TILT_GRID):  # the first crossing, then bisection within it
            if forces[k] <= pull <= forces[k + 1]:
                a, b, fa = grid[k], grid[k + 1], forces[k]
                for _ in range(30):  # 2 deg / 2^30: far below the load cells' resolution
                    mid = 0.5 * (a + b)
                    f = self.loads(mid, hm_volume).aux_hook_force
                    if (f < pull) == (fa < pull):
                        a, fa = mid, f
                    else:
                        b = mid
                return 0.5 * (a + b)
        return None
