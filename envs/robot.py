"""The household robot: a ManiSkill agent moved on ALFRED's navigation grid.

Like AI2-THOR's agent it is a body that teleports between grid poses rather than a wheeled base
under torque control: its joints are virtual (``root_x``, ``root_y`` prismatic, ``root_yaw``
about z, ``head_pitch`` about the camera's left axis) and every ALFRED action sets their targets
exactly. The body is visible (base, torso, head, a hand that carries the held object) so that the
third-person camera shows where the robot is, but it has no collision shapes: what it may walk
into is decided on the navigation grid, as AI2-THOR's capsule check does.

Joint conventions: yaw 0 faces +x, positive yaw turns left (counter-clockwise from above);
``head_pitch`` positive looks down, as AI2-THOR's camera horizon.
"""

from __future__ import annotations

import math

import sapien
import torch
from mani_skill.agents.base_agent import BaseAgent
from mani_skill.agents.controllers import PDJointPosControllerConfig
from mani_skill.agents.registration import register_agent

EYE_HEIGHT = 1.5
"""Camera height above the floor (AI2-THOR's standing agent sees from about 1.5 m)."""

HAND_OFFSET = (0.45, -0.12, -0.28)
"""Where a held object is carried, in the camera frame (x forward, y left, z up): ahead, low and
slightly right, so it is in view without hiding the scene."""

JOINTS = ("root_x", "root_y", "root_yaw", "head_pitch")

HORIZON_LIMITS = (-30.0, 60.0)
"""AI2-THOR's camera horizon range in degrees (negative looks up)."""


def _material(rgba) -> sapien.render.RenderMaterial:
    return sapien.render.RenderMaterial(base_color=list(rgba), roughness=0.5)


@register_agent()
class HouseholdRobot(BaseAgent):
    """ALFRED-style household robot: virtual base joints, a pitching head camera link.

    The registered ManiSkill agent of ``HouseholdSimEnv`` (``.sim.agent``); only the sim moves it,
    through ``teleport``: users and tasks act with ALFRED's actions instead.
    """

    uid = "vsgm_household_robot"
    fix_root_link = True

    @property
    def _controller_configs(self):
        """Absolute joint targets: the environment writes the exact grid pose each action."""
        return dict(
            pd_joint_pos=PDJointPosControllerConfig(
                list(JOINTS), None, None, stiffness=1e5, damping=1e4, force_limit=1e6, normalize_action=False
            )
        )

    def _load_articulation(self, initial_pose=None):
        builder = self.scene.create_articulation_builder()
        builder.initial_pose = initial_pose if initial_pose is not None else sapien.Pose()
        x_to_y = [math.cos(math.pi / 4), 0.0, 0.0, math.sin(math.pi / 4)]
        x_to_z = [math.cos(-math.pi / 4), 0.0, math.sin(-math.pi / 4), 0.0]
        chain = [
            ("base", None, None, None, sapien.Pose()),
            ("x_link", "root_x", "prismatic", [-50.0, 50.0], sapien.Pose()),
            ("y_link", "root_y", "prismatic", [-50.0, 50.0], sapien.Pose(q=x_to_y)),
            ("body", "root_yaw", "revolute", [-1e4, 1e4], sapien.Pose(q=x_to_z)),
            (
                "camera_link",
                "head_pitch",
                "revolute",
                [math.radians(a) for a in HORIZON_LIMITS],
                sapien.Pose([0.0, 0.0, EYE_HEIGHT], x_to_y),
            ),
        ]
        parent = None
        for link_name, joint_name, joint_type, limits, frame in chain:
            link = builder.create_link_builder(parent)
            link.set_name(link_name)
            link.set_mass_and_inertia(1.0, sapien.Pose(), [1e-2, 1e-2, 1e-2])
            if joint_name is not None:
                child_frame = sapien.Pose(q=frame.q)
                link.set_joint_name(joint_name)
                link.set_joint_properties(joint_type, [limits], frame, child_frame, friction=0.0, damping=0.0)
            if link_name == "body":
                self._add_body_visuals(link)
            if link_name == "camera_link":
                self._add_head_visuals(link)
            parent = link
        self.robot = builder.build(name=self.uid)
        self.robot_link_names = [link.name for link in self.robot.get_links()]

    @staticmethod
    def _add_body_visuals(link) -> None:
        """Base, torso and an arm, in the yaw link's frame (origin on the floor, +x forward)."""
        shell, dark, accent = (
            _material([0.93, 0.93, 0.95, 1]),
            _material([0.2, 0.22, 0.26, 1]),
            _material([0.1, 0.45, 0.85, 1]),
        )
        link.add_cylinder_visual(sapien.Pose([0, 0, 0.1], [0.7071068, 0, 0.7071068, 0]), 0.2, 0.1, material=dark)
        link.add_cylinder_visual(sapien.Pose([0, 0, 0.6], [0.7071068, 0, 0.7071068, 0]), 0.13, 0.4, material=shell)
        link.add_box_visual(sapien.Pose([0.0, 0, 1.3]), [0.06, 0.06, 0.12], material=dark)
        link.add_box_visual(sapien.Pose([0.12, -0.16, 0.95]), [0.16, 0.03, 0.03], material=accent)

    @staticmethod
    def _add_head_visuals(link) -> None:
        """Head in the camera link's frame (x forward); kept behind the camera's near plane."""
        link.add_box_visual(sapien.Pose([-0.12, 0, 0.0]), [0.08, 0.12, 0.08], material=_material([0.93, 0.93, 0.95, 1]))
        link.add_box_visual(
            sapien.Pose([-0.035, 0, 0.0]), [0.005, 0.09, 0.03], material=_material([0.05, 0.05, 0.05, 1])
        )

    def _after_init(self):
        self.camera_link = self.robot.links_map["camera_link"]
        for link in self.robot.links:
            link.disable_gravity = True

    def teleport(self, x: float, y: float, yaw: float, pitch: float) -> None:
        """Puts the robot exactly at a pose and holds it there (joint targets = pose)."""
        qpos = self._joint_targets(x, y, yaw, pitch)
        self.robot.set_qpos(qpos)
        self.robot.set_qvel(torch.zeros_like(qpos))
        self.set_action(qpos)

    def hold(self, x: float, y: float, yaw: float, pitch: float) -> None:
        """Sets the joint targets of a pose without moving the joints (a restored state brings their
        positions, as the physics left them after the last action)."""
        self.set_action(self._joint_targets(x, y, yaw, pitch))

    def _joint_targets(self, x: float, y: float, yaw: float, pitch: float) -> torch.Tensor:
        return torch.tensor([[x, y, yaw, pitch]], dtype=torch.float32, device=self.device)

    def hand_pose(self) -> sapien.Pose:
        """World pose at which the held object is carried."""
        return self.camera_link.pose.sp * sapien.Pose(list(HAND_OFFSET))

    def camera_pose(self) -> sapien.Pose:
        return self.camera_link.pose.sp
