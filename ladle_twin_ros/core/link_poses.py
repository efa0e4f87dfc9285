"""The crane's link poses from its joint positions: forward kinematics over the URDF's tree,
as robot_state_publisher computes them for ``/tf``.

Each joint of the URDF moves its child link relative to its parent: the joint's origin
(``xyz``, ``rpy``), then the motion about or along its axis (revolute/continuous: a rotation
by q; prismatic: a translation by q; fixed: none). The crane's closed loop (the aux pin
held to the ladle, a PyBullet constraint) is not in the URDF's tree: its joint positions come
from the crane model, which keeps the loop closed.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections.abc import Mapping
from dataclasses import dataclass

from ladle_twin_ros.core.validation import InputError

Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]  # x, y, z, w (geometry_msgs/Quaternion)
IDENTITY: Quat = (0.0, 0.0, 0.0, 1.0)
MOVING = ("revolute", "continuous", "prismatic")


@dataclass(frozen=True)
class UrdfJoint:
    name: str
    kind: str  # revolute, continuous, prismatic, fixed, floating
    parent: str
    child: str
    xyz: Vec3
    rpy: Vec3
    axis: Vec3  # unit


@dataclass(frozen=True)
class Transform:
    """The child link's frame in the parent's (geometry_msgs/Transform), m."""

    parent: str
    child: str
    translation: Vec3
    rotation: Quat


def _vec(text: str | None, default: Vec3) -> Vec3:
    if text is None:
        return default
    parts = [float(v) for v in text.split()]
    if len(parts) != 3:
        raise InputError(f"URDF: expected three numbers, got {text!r}")
    return parts[0], parts[1], parts[2]


def urdf_joints(urdf: str) -> tuple[UrdfJoint, ...]:
    """The joints of a URDF text, in document order."""
    try:
        robot = ET.fromstring(urdf)
    except ET.ParseError as exc:
        raise InputError(f"URDF: {exc}") from exc
    joints = []
    for j in robot.iter("joint"):
        parent, child = j.find("parent"), j.find("child")
        if parent is None or child is None:
            raise InputError(f"URDF joint {j.get('name')!r}: needs a parent and a child")
        origin, axis = j.find("origin"), j.find("axis")
        ax = _vec(axis.get("xyz") if axis is not None else None, (1.0, 0.0, 0.0))
        norm = math.sqrt(sum(a * a for a in ax))
        if norm == 0.0:
            raise InputError(f"URDF joint {j.get('name')!r}: zero axis")
        joints.append(UrdfJoint(
            str(j.get("name")), str(j.get("type")), str(parent.get("link")), str(child.get("link")),
            _vec(origin.get("xyz") if origin is not None else None, (0.0, 0.0, 0.0)),
            _vec(origin.get("rpy") if origin is not None else None, (0.0, 0.0, 0.0)),
            (ax[0] / norm, ax[1] / norm, ax[2] / norm)))
    return tuple(joints)


def root_link(joints: tuple[UrdfJoint, ...]) -> str:
    """The one link that is no joint's child."""
    children = {j.child for j in joints}
    roots = {j.parent for j in joints} - children
    if len(roots) != 1:
        raise InputError(f"URDF: expected one root link, found {sorted(roots)}")
    return roots.pop()


def quat_mul(a: Quat, b: Quat) -> Quat:
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return (aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz)


def rotate(q: Quat, v: Vec3) -> Vec3:
    """``v`` rotated by the unit quaternion ``q``."""
    x, y, z, w = quat_mul(quat_mul(q, (v[0], v[1], v[2], 0.0)), (-q[0], -q[1], -q[2], q[3]))
    del w
    return x, y, z


def axis_angle(axis: Vec3, angle: float) -> Quat:
    s = math.sin(0.5 * angle)
    return axis[0] * s, axis[1] * s, axis[2] * s, math.cos(0.5 * angle)


def from_rpy(rpy: Vec3) -> Quat:
    """URDF's fixed-axis roll, pitch, yaw: R = Rz(yaw) Ry(pitch) Rx(roll)."""
    roll, pitch, yaw = rpy
    return quat_mul(axis_angle((0.0, 0.0, 1.0), yaw),
                    quat_mul(axis_angle((0.0, 1.0, 0.0), pitch), axis_angle((1.0, 0.0, 0.0), roll)))


def joint_transform(joint: UrdfJoint, position: float = 0.0) -> Transform:
    """The child's frame in the parent's at joint ``position`` (rad or m)."""
    origin = from_rpy(joint.rpy)
    if joint.kind in ("revolute", "continuous"):
        turned = quat_mul(origin, axis_angle(joint.axis, position))
        return Transform(joint.parent, joint.child, joint.xyz, turned)
    if joint.kind == "prismatic":
        ax, ay, az = joint.axis
        dx, dy, dz = rotate(origin, (ax * position, ay * position, az * position))
        return Transform(joint.parent, joint.child, (joint.xyz[0] + dx, joint.xyz[1] + dy, joint.xyz[2] + dz),
                         origin)
    return Transform(joint.parent, joint.child, joint.xyz, origin)


def moving_transforms(joints: tuple[UrdfJoint, ...], positions: Mapping[str, float]) -> list[Transform]:
    """The transforms of the moving joints (``/tf``) at ``positions`` (by joint name; KeyError
    names a missing one)."""
    return [joint_transform(j, positions[j.name]) for j in joints if j.kind in MOVING]


def fixed_transforms(joints: tuple[UrdfJoint, ...]) -> list[Transform]:
    """The transforms of the fixed joints (``/tf_static``; a floating joint's pose is the
    publisher's own, on ``/tf``)."""
    return [joint_transform(j) for j in joints if j.kind == "fixed"]


Pose = tuple[Vec3, Quat]


def world_poses(joints: tuple[UrdfJoint, ...], positions: Mapping[str, float]) -> dict[str, Pose]:
    """Each link's frame in the root link's, composed along the tree (``positions`` of every
    moving joint, by name)."""
    poses: dict[str, Pose] = {root_link(joints): ((0.0, 0.0, 0.0), IDENTITY)}
    by_child = {j.child: j for j in joints}
    pending = [j.child for j in joints]
    while pending:
        left = []
        for child in pending:
            j = by_child[child]
            if j.parent not in poses:
                left.append(child)
                continue
            (px, py, pz), pq = poses[j.parent]
            t = joint_transform(j, positions[j.name] if j.kind in MOVING else 0.0)
            dx, dy, dz = rotate(pq, t.translation)
            poses[child] = ((px + dx, py + dy, pz + dz), quat_mul(pq, t.rotation))
        if len(left) == len(pending):
            raise InputError(f"URDF: links {sorted(left)} do not hang from the root")
        pending = left
    return poses
