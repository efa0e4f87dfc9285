"""Forward kinematics over the URDF (what /tf carries): closed-form cases, and the crane's link
frames against PyBullet's own after a tilt with trolley travel."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from ladle_twin_ros.core.crane_model import CraneModel, DriveCommand
from ladle_twin_ros.core.crane_urdf import crane_urdf, hm_surface_transform
from ladle_twin_ros.core.kinematics import commands_from_tilt
from ladle_twin_ros.core.link_poses import (
    fixed_transforms,
    moving_transforms,
    quat_mul,
    root_link,
    rotate,
    urdf_joints,
    world_poses,
)
from ladle_twin_ros.core.plant import Plant
from ladle_twin_ros.core.validation import InputError

ARM = """<robot name="arm">
  <link name="base"/><link name="slide"/><link name="arm"/><link name="tip"/>
  <joint name="travel" type="prismatic"><parent link="base"/><child link="slide"/>
    <origin xyz="0 0 1" rpy="0 0 1.5707963267948966"/><axis xyz="1 0 0"/></joint>
  <joint name="swing" type="revolute"><parent link="slide"/><child link="arm"/>
    <origin xyz="0 0 0"/><axis xyz="0 1 0"/></joint>
  <joint name="tool" type="fixed"><parent link="arm"/><child link="tip"/><origin xyz="0 0 -2"/></joint>
</robot>"""


def _close(a: tuple[float, ...], b: tuple[float, ...], tol: float) -> bool:
    return all(abs(x - y) <= tol for x, y in zip(a, b, strict=True))


def test_closed_form_chain() -> None:
    """Travel 3 m along x of a frame yawed 90 deg (world +y), swing 90 deg about y: the tip
    2 m below the arm ends up 2 m along the slide's -x (world -y)."""
    joints = urdf_joints(ARM)
    assert root_link(joints) == "base"
    poses = world_poses(joints, {"travel": 3.0, "swing": math.pi / 2})
    assert _close(poses["slide"][0], (0.0, 3.0, 1.0), 1e-12)
    # about y by +90 deg, -z goes to -x; the slide's -x is the world's -y
    assert _close(poses["tip"][0], (0.0, 1.0, 1.0), 1e-12)
    assert _close(rotate(poses["tip"][1], (1.0, 0.0, 0.0)), (0.0, 0.0, -1.0), 1e-12)
    assert [t.child for t in moving_transforms(joints, {"travel": 0.0, "swing": 0.0})] == ["slide", "arm"]
    (tool,) = fixed_transforms(joints)
    assert (tool.parent, tool.child, tool.translation) == ("arm", "tip", (0.0, 0.0, -2.0))
    with pytest.raises(KeyError, match="swing"):
        world_poses(joints, {"travel": 0.0})


def test_bad_urdf_is_one_input_error() -> None:
    with pytest.raises(InputError, match="URDF"):
        urdf_joints("<robot><joint name='x'")
    with pytest.raises(InputError, match="one root"):
        root_link(urdf_joints("<robot><joint name='a' type='fixed'><parent link='p'/><child link='c'/></joint>"
                              "<joint name='b' type='fixed'><parent link='q'/><child link='d'/></joint></robot>"))


def test_crane_link_frames_equal_pybullets_within_a_millimetre(plant: Plant) -> None:
    """The crane tilted to 60 deg with its trolleys moving: every link's frame composed from the
    joint states equals PyBullet's within 1 mm and 1e-6 in orientation."""
    t = np.linspace(0.0, 30.0, 31)
    tilt = np.radians(np.clip(2.0 * t, 0.0, 60.0))
    cmd = commands_from_tilt(t, tilt, plant)
    joints = urdf_joints(crane_urdf(plant))
    with CraneModel(plant, time_step=0.005) as model:
        for k in range(t.size - 1):
            model.set_command(DriveCommand(cmd.main_hoist_rpm[k], cmd.aux_hoist_rpm[k],
                                           cmd.main_trolley_speed[k] + 0.05, cmd.aux_trolley_speed[k] + 0.05))
            model.run_for(1.0)
        state = model.state()
        frames = model.link_frames()
    assert math.degrees(state.tilt) > 50.0
    poses = world_poses(joints, dict(zip(state.joint_names, state.position, strict=True)))
    assert set(poses) == set(frames)
    for link, (position, orientation) in frames.items():
        ours, q = poses[link]
        assert _close(ours, position, 1e-3), (link, ours, position)
        dot = abs(sum(a * b for a, b in zip(q, orientation, strict=True)))  # q and -q: one rotation
        assert dot == pytest.approx(1.0, abs=1e-6), (link, q, orientation)


def test_the_hm_disc_lies_on_the_free_surface_and_level_in_the_world(plant: Plant) -> None:
    """At 40 deg, after the crane model found the free surface of its HM: the display disc's
    centre is on that surface (u = level, in the geometry's frame from the inner bottom) and its
    axis is vertical in the world; upright, at the level; no HM, on the bottom."""
    lad = plant.ladle
    t = np.linspace(0.0, 20.0, 21)
    cmd = commands_from_tilt(t, np.radians(np.clip(2.0 * t, 0.0, 40.0)), plant)
    with CraneModel(plant, time_step=0.005) as model:
        for k in range(t.size - 1):
            model.set_command(DriveCommand(cmd.main_hoist_rpm[k], cmd.aux_hoist_rpm[k],
                                           cmd.main_trolley_speed[k], cmd.aux_trolley_speed[k]))
            model.run_for(1.0)
        state, level = model.state(), model.free_surface_level
    assert level is not None and math.degrees(state.tilt) > 35.0
    (x, _, z), q = hm_surface_transform(plant, state.tilt, level)
    assert x == 0.0
    # on the plane u = cos(tilt) z - sin(tilt) x = level, z from the inner bottom
    assert math.cos(state.tilt) * (z + lad.trunnion_height) == pytest.approx(level, abs=1e-9)
    poses = world_poses(urdf_joints(crane_urdf(plant, display=True)),
                        dict(zip(state.joint_names, state.position, strict=True)))
    ladle_q = poses["ladle"][1]
    assert _close(rotate(quat_mul(ladle_q, q), (0.0, 0.0, 1.0)), (0.0, 0.0, 1.0), 1e-9)
    upright, q0 = hm_surface_transform(plant, 0.0, 2.0)
    assert _close(upright, (0.0, 0.0, 2.0 - lad.trunnion_height), 1e-12) and _close(q0, (0.0, 0.0, 0.0, 1.0), 1e-12)
    assert hm_surface_transform(plant, 0.5, None)[0] == (0.0, 0.0, -lad.trunnion_height)


def test_a_frame_prefix_names_every_link_and_no_joint(plant: Plant) -> None:
    """Several cranes in one TF tree: the display URDF's links (and so the frames the crane model
    posts) carry the prefix; the joints keep the names the joint states use."""
    plain, prefixed = (urdf_joints(crane_urdf(plant, display=True, frame_prefix=p)) for p in ("", "crane2/"))
    assert [j.name for j in prefixed] == [j.name for j in plain]
    assert [(j.parent, j.child) for j in prefixed] == [("crane2/" + j.parent, "crane2/" + j.child) for j in plain]
    assert root_link(prefixed) == "crane2/" + root_link(plain)
    links = ET.fromstring(crane_urdf(plant, display=True, frame_prefix="crane2/")).iter("link")
    assert all(link.get("name", "").startswith("crane2/") for link in links)
