"""URDF generation for the planar robots of the paper (Sec. V-A, V-B, V-C).

Every planar link is a uniform solid cylinder along its local x axis, from its
joint (at the link frame origin) to the next joint 1 m further; joints are
revolute about z, so the robot moves in the world x-y plane, and the world y
axis is "up" (the "height" of the paper).  Every link, tip links included,
carries an explicit ``<inertial>`` (pybullet gives a link without one mass 1)
and a cylinder ``<collision>`` shape so that distance queries work.  Tip links
(the end-effectors, the hip) hang on fixed joints and have zero mass.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

#: Default link geometry and mass: 1 m long, 1 kg, radius 5 cm.
LINK_LENGTH = 1.0
LINK_MASS = 1.0
LINK_RADIUS = 0.05
#: Joint limits of every planar joint: ±JOINT_LIMIT rad, |qd| ≤ VELOCITY_LIMIT rad/s,
#: |u| ≤ EFFORT_LIMIT N·m.
JOINT_LIMIT = math.pi
VELOCITY_LIMIT = 10.0
EFFORT_LIMIT = 1000.0


@dataclass(frozen=True)
class Link:
    """One cylinder link on a revolute-z joint.

    ``parent`` is the parent link's name; ``xyz`` and ``yaw`` place the joint in
    the parent link frame (m, rad).
    """

    name: str
    parent: str
    joint: str
    xyz: tuple[float, float, float] = (LINK_LENGTH, 0.0, 0.0)
    yaw: float = 0.0
    length: float = LINK_LENGTH
    mass: float = LINK_MASS
    radius: float = LINK_RADIUS


@dataclass(frozen=True)
class Tip:
    """A massless frame link on a fixed joint at ``xyz`` of ``parent``."""

    name: str
    parent: str
    xyz: tuple[float, float, float] = (LINK_LENGTH, 0.0, 0.0)


def _f(x: float) -> str:
    return repr(float(x))


def _inertial(mass: float, length: float, radius: float) -> str:
    # solid cylinder along x: Ixx = m r²/2, Iyy = Izz = m (3 r² + L²) / 12
    ixx = mass * radius**2 / 2.0
    iyy = mass * (3.0 * radius**2 + length**2) / 12.0
    return (
        f'    <inertial>\n      <origin xyz="{_f(length / 2)} 0 0" rpy="0 0 0"/>\n'
        f'      <mass value="{_f(mass)}"/>\n'
        f'      <inertia ixx="{_f(ixx)}" ixy="0" ixz="0" iyy="{_f(iyy)}" iyz="0" izz="{_f(iyy)}"/>\n'
        f"    </inertial>\n"
    )


_ZERO_INERTIAL = (
    '    <inertial>\n      <origin xyz="0 0 0" rpy="0 0 0"/>\n      <mass value="0"/>\n'
    '      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>\n    </inertial>\n'
)


def _cylinder(length: float, radius: float) -> str:
    geo = f'<cylinder radius="{_f(radius)}" length="{_f(length)}"/>'
    origin = f'<origin xyz="{_f(length / 2)} 0 0" rpy="0 {_f(math.pi / 2)} 0"/>'
    return (
        f"    <visual>\n      {origin}\n      <geometry>{geo}</geometry>\n    </visual>\n"
        f"    <collision>\n      {origin}\n      <geometry>{geo}</geometry>\n    </collision>\n"
    )


def planar_urdf(name: str, links: list[Link], tips: list[Tip], base: str = "base") -> str:
    """URDF text of a planar tree of revolute-z cylinder links with a fixed base."""
    out = [f'<?xml version="1.0"?>\n<robot name="{name}">\n']
    out.append(f'  <link name="{base}">\n{_ZERO_INERTIAL}  </link>\n')
    for l in links:
        out.append(f'  <link name="{l.name}">\n{_inertial(l.mass, l.length, l.radius)}{_cylinder(l.length, l.radius)}  </link>\n')
        x, y, z = l.xyz
        out.append(
            f'  <joint name="{l.joint}" type="revolute">\n'
            f'    <parent link="{l.parent}"/>\n    <child link="{l.name}"/>\n'
            f'    <origin xyz="{_f(x)} {_f(y)} {_f(z)}" rpy="0 0 {_f(l.yaw)}"/>\n'
            f'    <axis xyz="0 0 1"/>\n'
            f'    <limit lower="{_f(-JOINT_LIMIT)}" upper="{_f(JOINT_LIMIT)}" '
            f'effort="{_f(EFFORT_LIMIT)}" velocity="{_f(VELOCITY_LIMIT)}"/>\n'
            f'    <dynamics damping="0" friction="0"/>\n'
            f"  </joint>\n"
        )
    for t in tips:
        x, y, z = t.xyz
        out.append(f'  <link name="{t.name}">\n{_ZERO_INERTIAL}  </link>\n')
        out.append(
            f'  <joint name="{t.name}_fixed" type="fixed">\n'
            f'    <parent link="{t.parent}"/>\n    <child link="{t.name}"/>\n'
            f'    <origin xyz="{_f(x)} {_f(y)} {_f(z)}" rpy="0 0 0"/>\n  </joint>\n'
        )
    out.append("</robot>\n")
    return "".join(out)


def planar7_urdf(n_links: int = 7) -> str:
    """The arm of Sec. V-A: ``n_links`` 1 m links in series from the origin.

    At q = 0 the arm lies along +x (horizontal; gravity, if on, is −y).
    Joints ``joint_1`` … ``joint_n``, links ``link_1`` …, tip frame ``ee``.
    """
    links = [
        Link(f"link_{i}", "base" if i == 1 else f"link_{i - 1}", f"joint_{i}", xyz=(0.0, 0.0, 0.0) if i == 1 else (LINK_LENGTH, 0, 0))
        for i in range(1, n_links + 1)
    ]
    return planar_urdf(f"planar{n_links}", links, [Tip("ee", f"link_{n_links}")])


def planar_two_arm_urdf(torso_links: int = 3, arm_links: int = 5) -> str:
    """The two-arm robot of Sec. V-B/V-C: a torso and two arms, 1 m links.

    The torso (``torso_joint_1..3``, links ``torso_1..3``) starts at the origin
    pointing up (+y) at q = 0.  Both arms branch from the top of the torso (the
    end of ``torso_3``, at (0, 3) m at q = 0): the left arm (``left_joint_1..5``)
    points to −x, the right arm (``right_joint_1..5``) to +x, so q = 0 is a "T".
    Frames: ``hip`` = the top of the torso, where the arms branch (the point
    the paper keeps at 2.5 m height; reachable heights 0…3 m), ``left_ee`` and
    ``right_ee`` = the arm tips.  Joint order: torso, left arm, right arm.
    """
    L = LINK_LENGTH
    links = []
    for i in range(1, torso_links + 1):
        if i == 1:
            links.append(Link("torso_1", "base", "torso_joint_1", xyz=(0, 0, 0), yaw=math.pi / 2))
        else:
            links.append(Link(f"torso_{i}", f"torso_{i - 1}", f"torso_joint_{i}"))
    top = f"torso_{torso_links}"
    for side, yaw in (("left", math.pi / 2), ("right", -math.pi / 2)):
        for i in range(1, arm_links + 1):
            if i == 1:
                links.append(Link(f"{side}_1", top, f"{side}_joint_1", xyz=(L, 0, 0), yaw=yaw))
            else:
                links.append(Link(f"{side}_{i}", f"{side}_{i - 1}", f"{side}_joint_{i}"))
    tips = [Tip("hip", top), Tip("left_ee", f"left_{arm_links}"), Tip("right_ee", f"right_{arm_links}")]
    return planar_urdf("planar_two_arm", links, tips)
