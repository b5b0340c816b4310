"""A simulated Sawyer arm: one Metaworld scene, driven over topics.

Publishes the observation (std_msgs/Float32MultiArray, 39 values) on ``observation_topic``, steps the scene with
every action (4 values) received on ``action_topic``, publishes ``/amfea/arm/joint_states`` (sensor_msgs/JointState)
and, at the end of every episode, ``/amfea/arm/episode_goal`` (geometry_msgs/PointStamped), then
``/amfea/arm/episode_success`` (std_msgs/Bool) and ``/amfea/arm/episode_return`` (std_msgs/Float64), all latched.

A goal commanded on ``/amfea/arm/goal`` (geometry_msgs/PointStamped, frame ``world``, metres; latched) starts a new
episode at that goal, shown in the observation's last 3 values as Metaworld does. A goal outside the task's goal
space, in another frame, non-finite, or for a task whose goal follows from an object, is refused with a log line and
a ``rejected.<reason>`` counter on /diagnostics, and the arm keeps its current goal.
"""

from __future__ import annotations

import time

import mujoco
import numpy as np
from geometry_msgs.msg import PointStamped
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool, Float32MultiArray, Float64

from ..core.tasks import ACT_DIM, canonical_task_name
from ..envs.metaworld_env import (
    command_goal,
    commandable_goal,
    goal_position,
    goal_seed,
    goal_space,
    make_env,
    seed_goal,
)
from ..transport import names, qos
from ..transport.convert import from_field, to_field
from ..transport.names import task_slug
from .common import Health, declare_settings, run_node


class ArmSimNode(Node):
    def work_in_hand(self) -> bool:
        """Nothing a stop could lose: a signal ends this node cleanly (exit 0)."""
        return False

    def __init__(self) -> None:
        super().__init__("arm_sim")
        settings = declare_settings(self, "arm_sim")
        self.health = Health(self, "arm_sim")
        self.p = p = settings.arm
        self.steps = settings.evaluation.steps
        self.task = canonical_task_name(p.task)
        base = f"{names.POLICY}/{task_slug(self.task, 0, False)}"
        self.env = make_env(self.task, max_steps=self.steps)
        seed_goal(self.env, goal_seed(settings.run.seed, self.task), freeze=True)  # the goal the evolver used
        model = self.env.model
        self.joints = [j for j in range(model.njnt) if model.jnt_type[j] in (2, 3)]  # slide and hinge joints
        self.joint_names = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j) for j in self.joints]
        self.pub_obs = self.create_publisher(Float32MultiArray, p.observation_topic or f"{base}/observation",
                                             qos.STREAM)
        self.pub_joints = self.create_publisher(JointState, f"{names.ARM}/joint_states", qos.STREAM)
        self.pub_success = self.create_publisher(Bool, f"{names.ARM}/episode_success", qos.LATCHED)
        self.pub_return = self.create_publisher(Float64, f"{names.ARM}/episode_return", qos.LATCHED)
        self.pub_goal = self.create_publisher(PointStamped, f"{names.ARM}/episode_goal", qos.LATCHED)
        self.create_subscription(PointStamped, f"{names.ARM}/goal", self.on_goal, qos.LATCHED)
        self.create_subscription(Float32MultiArray, p.action_topic or f"{base}/action", self.on_action,
                                 qos.STREAM)
        self.create_timer(p.resend_period_s, self.resend)
        self.episode = 0
        self.finished = False
        self.reset()
        self.get_logger().info(f"arm on {self.task}: {self.steps}-step episodes")

    def reset(self) -> None:
        self.obs, _ = self.env.reset()
        self.t, self.ret, self.success = 0, 0.0, False
        self.publish()

    def publish(self) -> None:
        self.last_sent = time.monotonic()
        self.pub_obs.publish(Float32MultiArray(data=to_field(self.obs, np.float32)))
        js = JointState()
        js.header.stamp = self.get_clock().now().to_msg()
        js.name = self.joint_names
        qpos, qvel = self.env.data.qpos, self.env.data.qvel
        adr = self.env.model.jnt_qposadr[self.joints]
        dadr = self.env.model.jnt_dofadr[self.joints]
        js.position = qpos[adr].astype(float).tolist()
        js.velocity = qvel[dadr].astype(float).tolist()
        self.pub_joints.publish(js)

    def resend(self) -> None:
        """Until a controller answers, repeat the current observation (it may have started after us)."""
        if not self.finished and time.monotonic() - self.last_sent > self.p.resend_period_s:
            self.publish()

    def point(self, xyz) -> PointStamped:
        msg = PointStamped()
        msg.header.stamp, msg.header.frame_id = self.get_clock().now().to_msg(), "world"
        msg.point.x, msg.point.y, msg.point.z = (float(v) for v in xyz)
        return msg

    def on_goal(self, msg) -> None:
        """A commanded goal: a new episode at it, or a refusal that keeps the current goal."""
        xyz = np.array([msg.point.x, msg.point.y, msg.point.z])
        low, high = goal_space(self.env)
        keep = f"keeping the goal {np.round(goal_position(self.env), 3).tolist()}"
        if msg.header.frame_id != "world":
            return self.health.reject("goal_frame", f"goal in frame {msg.header.frame_id[:40]!r}, expected 'world'; "
                                                    f"{keep}")
        if not commandable_goal(self.env):
            return self.health.reject("goal_not_commandable", f"the goal of {self.task} follows from its object; "
                                                              f"{keep}")
        if not (np.all(np.isfinite(xyz)) and np.all(xyz >= low) and np.all(xyz <= high)):
            return self.health.reject("goal_out_of_space", f"goal {xyz.tolist()} outside {self.task}'s goal space "
                                                           f"{low.tolist()} .. {high.tolist()}; {keep}")
        command_goal(self.env, xyz)
        self.health.count("goals")
        self.get_logger().info(f"new goal {np.round(xyz, 4).tolist()}: episode {self.episode} starts there")
        self.finished = False
        self.reset()

    def on_action(self, msg) -> None:
        action = from_field(msg.data, np.float32)
        if self.finished:
            return
        if action.shape != (ACT_DIM,) or not np.all(np.isfinite(action)):
            return self.health.reject("bad_action", f"action must be {ACT_DIM} finite values, got {action[:8]}")
        self.health.count("actions")
        self.obs, reward, _, _, info = self.env.step(np.clip(action, -1.0, 1.0))
        self.t += 1
        self.ret += float(reward)
        self.success |= bool(info["success"])
        if self.t >= self.steps or (self.success and self.p.end_on_success):
            self.pub_goal.publish(self.point(goal_position(self.env)))
            self.pub_success.publish(Bool(data=self.success))
            self.pub_return.publish(Float64(data=self.ret))
            self.get_logger().info(f"episode {self.episode}: success {self.success}, return {self.ret:.1f}")
            self.episode += 1
            if self.p.max_episodes and self.episode >= self.p.max_episodes:
                self.finished = True
                return
            self.reset()
        else:
            self.publish()


def main(argv: list[str] | None = None) -> int:
    return run_node(ArmSimNode, argv)


if __name__ == "__main__":
    raise SystemExit(main())
