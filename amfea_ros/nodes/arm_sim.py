"""A simulated Sawyer arm: one Metaworld scene, driven over topics or commanded as a ROS 2 action.

Publishes the observation (std_msgs/Float32MultiArray, 39 values, labelled; docs/ros_api.md "Vectors") on
``observation_topic``, steps the scene with every action (4 values) received on ``action_topic``, and publishes
``amfea/arm/joint_states`` (sensor_msgs/JointState: the Sawyer's joints, then the task object's own joints, e.g.
``doorjoint``, ``goal_slidey``; each named), ``amfea/arm/markers`` (visualization_msgs/MarkerArray in frame
``world``: goal, hand, objects) and, at the end of every episode, ``amfea/arm/episodes`` (amfea_msgs/EpisodeResult:
episode number, task, goal, success, return, steps), ``amfea/arm/episode_goal``, ``episode_success`` and
``episode_return`` (latched).

Commanding: the action ``amfea/arm/run_episode`` (amfea_msgs/action/RunEpisode: a target or an empty frame to draw
one, feedback every step, a result), or a goal on ``amfea/arm/goal`` (geometry_msgs/PointStamped, frame ``world``,
metres; from a default or a latched publisher). A new goal, by either way, preempts the running episode (an action's
ends canceled); a cancel ends it. A goal outside the task's goal space, in another frame, non-finite, or for a task
whose goal follows from an object, is refused with a log line and a ``rejected.<reason>`` counter on /diagnostics.
"""

from __future__ import annotations

import array
import math
import time
from dataclasses import dataclass

import mujoco
import numpy as np
from geometry_msgs.msg import Point, PointStamped
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.action.server import GoalEvent
from rclpy.qos import QoSProfile, qos_profile_sensor_data
from rclpy.task import Future
from sensor_msgs.msg import CameraInfo, Image, JointState
from std_msgs.msg import Bool, Float32MultiArray, Float64
from visualization_msgs.msg import Marker, MarkerArray

from ..core.tasks import ACT_DIM, canonical_task_name
from ..envs.camera import SceneCamera, intrinsics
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
from ..transport.convert import from_field
from ..transport.messages import OBSERVATION_LAYOUT, import_actions, import_messages, labelled
from ..transport.names import task_slug
from ..video import VideoError, choose_renderer
from .common import Health, SuiteNode, declare_settings, run_node

msg_types, _ = import_messages()
action_types = import_actions()
SAWYER_JOINT_PREFIX = "right_j"
"""The Sawyer's arm joints are right_j0..right_j6; the gripper's fingers r_close/l_close; the rest is the task's."""


@dataclass
class Episode:
    """The episode in progress and who commanded it (an action's goal handle, and the future its result awaits)."""

    commanded_by: str
    max_steps: int
    goal_handle: object = None
    done: Future | None = None


class ArmSimNode(SuiteNode):
    def work_in_hand(self) -> bool:
        """Nothing a stop could lose: a signal ends this node cleanly (exit 0)."""
        return False

    @property
    def finished(self) -> bool:
        """After its last episode (``max_episodes``) the arm stays up ``linger_s``, so that a subscriber that comes late
        still gets the latched outcome of the episode (a node that exits takes its latched samples with it)."""
        return self.ended_at is not None and time.monotonic() - self.ended_at >= self.linger_s

    def __init__(self) -> None:
        super().__init__("arm_sim")
        settings = declare_settings(self, "arm_sim", on_change=self.on_settings)
        self.health = Health(self, "arm_sim")
        self.p = p = settings.arm
        self.steps = settings.evaluation.steps
        self.task = canonical_task_name(p.task)
        base = f"{names.POLICY}/{task_slug(self.task, 0, False)}"
        self.env = make_env(self.task, max_steps=max(self.steps, 500))
        self.draws = np.random.default_rng(goal_seed(settings.run.seed, self.task) + 1)  # goals drawn for actions
        seed_goal(self.env, goal_seed(settings.run.seed, self.task), freeze=True)  # the goal the evolver used
        model = self.env.model
        self.joints = [j for j in range(model.njnt) if model.jnt_type[j] in (2, 3)]  # slide and hinge joints
        self.joint_names = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j) for j in self.joints]
        self.pub_obs = self.create_publisher(Float32MultiArray, p.observation_topic or f"{base}/observation",
                                             qos.STREAM)
        self.pub_joints = self.create_publisher(JointState, f"{names.ARM}/joint_states", qos.STREAM)
        self.pub_markers = self.create_publisher(MarkerArray, f"{names.ARM}/markers", qos.STREAM)
        self.pub_success = self.create_publisher(Bool, f"{names.ARM}/episode_success", qos.LATCHED)
        self.pub_return = self.create_publisher(Float64, f"{names.ARM}/episode_return", qos.LATCHED)
        self.pub_goal = self.create_publisher(PointStamped, f"{names.ARM}/episode_goal", qos.LATCHED)
        self.pub_episodes = self.create_publisher(msg_types.EpisodeResult, f"{names.ARM}/episodes", qos.LATCHED_MANY)
        # a goal from a latched publisher that published before we started, or from a default (volatile) one
        qos.subscribe_any(self, PointStamped, f"{names.ARM}/goal", self.on_goal, (qos.LATCHED, qos.RELIABLE_VOLATILE))
        # actions from the suite's policy server (reliable) or any best-effort controller
        qos.subscribe_any(self, Float32MultiArray, p.action_topic or f"{base}/action", self.on_action,
                          (qos.STREAM, qos.BEST_EFFORT_STREAM))
        self.action_server = ActionServer(self, action_types.RunEpisode, f"{names.ARM}/run_episode",
                                          execute_callback=self.execute, goal_callback=self.on_action_goal,
                                          handle_accepted_callback=self.on_accepted,
                                          cancel_callback=lambda handle: CancelResponse.ACCEPT,
                                          # a whole episode of feedback kept for a client whose reader keeps as
                                          # many (a client's default depth is 10)
                                          feedback_pub_qos_profile=QoSProfile(depth=self.env.max_path_length))
        self.camera = self.start_camera(p)
        self.create_timer(p.resend_period_s, self.resend)
        self.awaiting = False  # an observation was sent and not yet acted on
        self.last_action = -math.inf  # when an action last arrived
        self.stale = 0
        self.episode = 0
        self.linger_s = settings.transport.linger_s
        self.ended_at: float | None = None  # when the last of max_episodes ended; it then lingers, then exits
        self.current = Episode("start", self.steps)
        self.reset()
        self.get_logger().info(f"arm on {self.task}: {self.steps}-step episodes; joints {self.joint_names}")

    def start_camera(self, p) -> SceneCamera | None:
        """The scene's camera on ``amfea/arm/camera/image_raw`` and ``camera_info`` (sensor-data QoS), or None: off
        (``camera_rate_hz`` 0), or no GL library here (said once in the log; the arm runs on without it)."""
        if p.camera_rate_hz <= 0:
            return None
        try:
            backend = choose_renderer()
        except VideoError as exc:
            self.get_logger().warning(f"no arm camera: {exc}")
            self.health.count("camera_unavailable")
            return None
        self.pub_image = self.create_publisher(Image, f"{names.ARM}/camera/image_raw", qos_profile_sensor_data)
        self.pub_camera_info = self.create_publisher(CameraInfo, f"{names.ARM}/camera/camera_info",
                                                     qos_profile_sensor_data)
        camera = SceneCamera(self.env.model, self.publish_frame, backend=backend, camera=p.camera_name,
                             width=p.camera_width, height=p.camera_height, rate_hz=p.camera_rate_hz)
        fx, fy, cx, cy = intrinsics(self.env.model, camera.camera, p.camera_width, p.camera_height)
        info = CameraInfo(width=p.camera_width, height=p.camera_height, distortion_model="plumb_bob")
        info.header.frame_id = p.camera_name
        info.d = [0.0] * 5
        info.k = [fx, 0.0, cx, 0.0, fy, cy, 0.0, 0.0, 1.0]
        info.r = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
        info.p = [fx, 0.0, cx, 0.0, 0.0, fy, cy, 0.0, 0.0, 0.0, 1.0, 0.0]
        self.camera_info = info
        self.get_logger().info(f"arm camera {p.camera_name!r} at {p.camera_rate_hz:g} Hz, {p.camera_width}x"
                               f"{p.camera_height} ({backend})")
        return camera

    def publish_frame(self, rgb: np.ndarray, stamp: float) -> None:
        """On the camera's thread: one rgb8 frame and its camera info, with the time of the state it shows."""
        msg = Image(height=rgb.shape[0], width=rgb.shape[1], encoding="rgb8", is_bigendian=0, step=rgb.shape[1] * 3)
        msg.header.frame_id = self.camera_info.header.frame_id
        msg.header.stamp.sec, msg.header.stamp.nanosec = int(stamp), int((stamp % 1) * 1e9)
        msg.data = array.array("B", rgb.tobytes())
        self.camera_info.header.stamp = msg.header.stamp
        self.pub_image.publish(msg)
        self.pub_camera_info.publish(self.camera_info)

    def close(self) -> None:
        if self.camera is not None:
            self.camera.close()

    def on_settings(self, settings) -> None:
        """``linger_s`` may be set at run time (the others are read-only)."""
        self.linger_s = settings.transport.linger_s

    # -- episodes -----------------------------------------------------------------------------------------------------
    def reset(self) -> None:
        self.obs, _ = self.env.reset()
        self.t, self.ret, self.success = 0, 0.0, False
        # The answer to the last observation of the scene replaced now may still be in flight: it is not for this
        # scene, and stepping with it would put a second, stale controller loop beside the first.
        self.stale = 1 if self.awaiting else 0
        self.distance = float(np.linalg.norm(self.obs[:3] - goal_position(self.env)))
        self.publish()

    def begin(self, episode: Episode) -> None:
        """A new episode at the env's current goal; a running one ends (an action's canceled), and is published."""
        previous = self.current
        pending = previous.done is not None and not previous.done.done()
        if pending or (self.t > 0 and self.ended_at is None):
            self.publish_episode("preempted by a new goal", ended=False)
        if pending:
            previous.done.set_result(self.outcome("preempted by a new goal", canceled=True))
        self.current = episode
        self.ended_at = None
        self.reset()

    def outcome(self, message: str, canceled: bool = False) -> dict:
        return {"success": self.success, "return": self.ret, "steps": self.t, "goal": goal_position(self.env),
                "message": message, "canceled": canceled}

    def end_episode(self, message: str, canceled: bool = False) -> None:
        self.publish_episode(message if canceled else "")
        if self.current.done is not None and not self.current.done.done():
            self.current.done.set_result(self.outcome(message, canceled))
        if self.p.max_episodes and self.episode >= self.p.max_episodes:
            self.ended_at = time.monotonic()
            self.get_logger().info(f"{self.episode} episodes run: exiting in {self.linger_s:g} s (the latched "
                                   "outcome stays up for late subscribers until then)")
            return
        self.t = 0  # nothing of it is left to preempt
        self.begin(Episode("repeat", self.steps))

    def publish_episode(self, note: str, ended: bool = True) -> None:
        """A finished episode as an EpisodeResult, and, when it ran to its end (not preempted), on the latched
        outcome topics; counts it."""
        goal = goal_position(self.env)
        if ended:
            self.pub_goal.publish(self.point(goal))
            self.pub_success.publish(Bool(data=self.success))
            self.pub_return.publish(Float64(data=self.ret))
        record = msg_types.EpisodeResult()
        record.header = self.point(goal).header
        record.episode, record.task = self.episode, self.task
        record.goal = Point(x=float(goal[0]), y=float(goal[1]), z=float(goal[2]))
        record.success, record.episode_return, record.steps = self.success, self.ret, self.t
        record.commanded_by = self.current.commanded_by
        self.pub_episodes.publish(record)
        self.get_logger().info(f"episode {self.episode}: success {self.success}, return {self.ret:.1f}, {self.t} "
                               f"steps ({self.current.commanded_by}{'; ' + note if note else ''})")
        self.episode += 1

    # -- publishing ---------------------------------------------------------------------------------------------------
    def publish(self) -> None:
        self.last_sent = time.monotonic()
        self.readers_at_send = self.pub_obs.get_subscription_count()
        self.awaiting = True
        self.pub_obs.publish(labelled(self.obs, OBSERVATION_LAYOUT))
        stamp = self.get_clock().now().to_msg()
        js = JointState()
        js.header.stamp = stamp
        js.name = self.joint_names
        qpos, qvel = self.env.data.qpos, self.env.data.qvel
        adr = self.env.model.jnt_qposadr[self.joints]
        dadr = self.env.model.jnt_dofadr[self.joints]
        js.position = qpos[adr].astype(float).tolist()
        js.velocity = qvel[dadr].astype(float).tolist()
        self.pub_joints.publish(js)
        self.pub_markers.publish(self.markers(stamp))
        if self.camera is not None and self.camera.error:
            self.get_logger().warning(f"the arm camera stopped: {self.camera.error}")
            self.health.count("camera_unavailable")
            self.camera = None
        if self.camera is not None:
            self.camera.offer(self.env.data)

    def markers(self, stamp) -> MarkerArray:
        """The goal (green sphere), the hand (blue sphere) and the task's objects (orange cubes) in frame world."""
        out = MarkerArray()
        points = [("goal", goal_position(self.env), (0.1, 0.8, 0.1), Marker.SPHERE, 0.04),
                  ("hand", self.obs[0:3], (0.1, 0.3, 0.9), Marker.SPHERE, 0.03)]
        for i, start in enumerate((4, 11)):
            if np.any(self.obs[start:start + 3]):
                points.append((f"object_{i}", self.obs[start:start + 3], (0.9, 0.5, 0.1), Marker.CUBE, 0.03))
        for k, (ns, xyz, colour, kind, size) in enumerate(points):
            m = Marker()
            m.header.stamp, m.header.frame_id = stamp, "world"
            m.ns, m.id, m.type, m.action = ns, k, kind, Marker.ADD
            m.pose.position.x, m.pose.position.y, m.pose.position.z = (float(v) for v in xyz)
            m.pose.orientation.w = 1.0
            m.scale.x = m.scale.y = m.scale.z = size
            m.color.r, m.color.g, m.color.b, m.color.a = (*colour, 1.0)
            out.markers.append(m)
        return out

    def resend(self) -> None:
        """Until a controller answers, repeat the current observation (it may have started after us). While a
        controller is answering (an action within ten periods) and the observation's readers are those it was sent
        to, an answer is only late: it is repeated ten times later, since a slow controller that answered both would
        step the arm twice on one observation."""
        if self.ended_at is None:
            now = time.monotonic()
            late = self.pub_obs.get_subscription_count() == self.readers_at_send and \
                now - self.last_action < 10 * self.p.resend_period_s
            if now - self.last_sent > self.p.resend_period_s * (10 if late else 1):
                self.publish()

    def point(self, xyz) -> PointStamped:
        msg = PointStamped()
        msg.header.stamp, msg.header.frame_id = self.get_clock().now().to_msg(), "world"
        msg.point.x, msg.point.y, msg.point.z = (float(v) for v in xyz)
        return msg

    # -- goals --------------------------------------------------------------------------------------------------------
    def goal_problem(self, msg: PointStamped) -> tuple[str, str] | None:
        """Why a commanded goal is refused (reason, text), or None. An empty frame is a goal to draw (actions)."""
        xyz = np.array([msg.point.x, msg.point.y, msg.point.z])
        low, high = goal_space(self.env)
        if msg.header.frame_id != "world":
            return "goal_frame", f"goal in frame {msg.header.frame_id[:40]!r}, expected 'world'"
        if not commandable_goal(self.env):
            return "goal_not_commandable", f"the goal of {self.task} follows from its object (send an empty frame "
            "to draw one)"
        if not (np.all(np.isfinite(xyz)) and np.all(xyz >= low) and np.all(xyz <= high)):
            return "goal_out_of_space", f"goal {xyz.tolist()} outside {self.task}'s goal space {low.tolist()} .. " \
                f"{high.tolist()}"
        return None

    def set_goal(self, msg: PointStamped) -> None:
        """The env's next episodes at ``msg``'s goal, or a goal drawn as Metaworld draws one (empty frame)."""
        if msg.header.frame_id == "":
            seed_goal(self.env, int(self.draws.integers(2**31)), freeze=True)
        else:
            command_goal(self.env, np.array([msg.point.x, msg.point.y, msg.point.z]))

    def ended_problem(self) -> tuple[str, str] | None:
        """Why no goal is taken any more: the last of max_episodes has run (the arm lingers, then exits)."""
        if self.ended_at is None:
            return None
        return "finished", f"the arm ran its {self.p.max_episodes} episodes (max_episodes) and is exiting"

    def on_goal(self, msg) -> None:
        """A goal on the topic: a new episode at it, or a refusal that keeps the current goal."""
        problem = self.ended_problem() or self.goal_problem(msg)
        if problem:
            keep = f"keeping the goal {np.round(goal_position(self.env), 3).tolist()}"
            return self.health.reject(problem[0], f"{problem[1]}; {keep}")
        self.set_goal(msg)
        self.health.count("goals")
        self.begin(Episode("topic", self.steps))
        self.get_logger().info(f"new goal {np.round(goal_position(self.env), 4).tolist()}: episode {self.episode} "
                               f"starts there")

    def on_action_goal(self, request) -> GoalResponse:
        target = request.target
        problem = self.ended_problem() or (None if target.header.frame_id == "" else self.goal_problem(target))
        limit = self.env.max_path_length
        if problem is None and request.max_steps > limit:
            problem = ("max_steps", f"max_steps {request.max_steps} beyond the scene's {limit}")
        if problem:
            self.health.reject(problem[0], f"action goal refused: {problem[1]}")
            return GoalResponse.REJECT
        return GoalResponse.ACCEPT

    def on_accepted(self, goal_handle) -> None:
        request = goal_handle.request
        self.set_goal(request.target)
        self.health.count("action_goals")
        episode = Episode("action" if request.target.header.frame_id else "drawn",
                          int(request.max_steps) or self.steps, goal_handle, Future())
        self.begin(episode)
        self.get_logger().info(f"action goal {np.round(goal_position(self.env), 4).tolist()} ({episode.commanded_by},"
                               f" {episode.max_steps} steps): episode {self.episode} starts there")
        goal_handle.execute()

    async def execute(self, goal_handle):
        episode = self.current
        outcome = await episode.done
        if outcome["canceled"]:
            if not goal_handle.is_cancel_requested:  # preempted: the server itself moves the goal to CANCELING
                goal_handle._update_state(GoalEvent.CANCEL_GOAL)  # rclpy has no public call for this transition
            goal_handle.canceled()
        else:
            goal_handle.succeed()
        result = action_types.RunEpisode.Result()
        result.success, result.episode_return, result.steps = outcome["success"], outcome["return"], outcome["steps"]
        result.target = self.point(outcome["goal"])
        result.message = outcome["message"]
        return result

    # -- stepping -----------------------------------------------------------------------------------------------------
    def on_action(self, msg) -> None:
        action = from_field(msg.data, np.float32)
        if self.ended_at is not None:
            return
        self.last_action = time.monotonic()
        if action.shape != (ACT_DIM,) or not np.all(np.isfinite(action)):
            return self.health.reject("bad_action", f"action must be {ACT_DIM} finite values, got {action[:8]}")
        if self.stale:
            self.stale -= 1
            return self.health.count("stale_actions")
        self.awaiting = False
        episode = self.current
        if episode.goal_handle is not None and episode.goal_handle.is_cancel_requested:
            return self.end_episode("canceled", canceled=True)
        self.health.count("actions")
        self.obs, reward, _, _, info = self.env.step(np.clip(action, -1.0, 1.0))
        self.t += 1
        self.ret += float(reward)
        self.success |= bool(info["success"])
        target = goal_position(self.env)
        self.distance = float(info.get("obj_to_target", np.linalg.norm(self.obs[:3] - target)))
        if episode.goal_handle is not None:
            feedback = action_types.RunEpisode.Feedback()
            feedback.step = self.t
            feedback.hand = Point(x=float(self.obs[0]), y=float(self.obs[1]), z=float(self.obs[2]))
            feedback.distance, feedback.episode_return = self.distance, self.ret
            episode.goal_handle.publish_feedback(feedback)
        if self.t >= episode.max_steps or (self.success and self.p.end_on_success):
            self.end_episode("success" if self.success else "steps ran out")
        else:
            self.publish()


def main(argv: list[str] | None = None) -> int:
    return run_node(ArmSimNode, argv)


if __name__ == "__main__":
    raise SystemExit(main())
