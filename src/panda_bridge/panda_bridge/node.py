"""`panda_bridge` node: skills as an action, scene resets, robot state and cameras.

A thin adapter: the arm itself is an ArmBackend (MuJoCo emulation by default, or the real Panda
through franka-interface), chosen by the `backend` parameter.

Offers (names and fields in docs/interfaces.md):
  ~/execute_skill  action  ExecuteSkill  (phase/progress feedback, cancel: the arm stops and holds)
  ~/move_tool      action  MoveTool      (the grasp frame to any pose, the hand empty: for calibration;
                                          progress/pose feedback, cancel: the arm stops and holds)
  ~/reset_scene    service ResetScene    (emulation only)
  ~/settle_world   service SettleWorld   (emulation only, for evaluation: the world run with the arm
                                          still until rods at rest, the true state then)
  ~/true_state     topic   WorldState    (emulation only, for evaluation; steady rate + after events)
  ~/robot_state    topic   WorldState    (ee pose and gripper width only: what perception may use)
  ~/alive          topic   std_msgs/String (reliable, transient local: "<host> <pid> <start ns>",
                                            this bridge's claim on the domain's arm; domain_guard.py)
  ~/task           topic   std_msgs/String (emulation only, transient local: the scene's task, sent
                                            at start and after every reset, before its first frame)
  /joint_states    topic   JointState
  /tf              topic   tf2_msgs/TFMessage: the arm's links (panda_link0..8, panda_hand, fingers,
                                            panda_hand_tcp) from each joint state, through arm_frames.py
  /<camera>/image_raw, /<camera>/depth/image_raw, /<camera>/camera_info, /<camera>/pose
"""
from __future__ import annotations

import threading
import time
import traceback

from geometry_msgs.msg import TransformStamped
from mde_core.world import WorldState
from mde_interfaces.action import ExecuteSkill
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from std_srvs.srv import Trigger
from tf2_msgs.msg import TFMessage

from mde_core import ros_convert

from .arm_frames import ArmFrames, ArmTransforms
from .backends import make_backend
from .camera_feed import CameraFeed
from .domain_guard import ArmClaim, Claim
from .scene_services import SceneServices, describe
from .tool_moves import ToolMoves

CAMERAS = ('overhead_camera', 'hand_camera')
ANNOUNCE_ACK_S = 2.0   # the most a reset waits for its scene announcement to be acknowledged
# latched: a subscriber that comes later (perception respawned) still learns the scene
LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)


class PandaBridge(Node):
    def __init__(self) -> None:
        super().__init__('panda_bridge')
        created = time.monotonic()
        self.arm_claim = ArmClaim(self)   # at once: a bridge starting beside this one sees it meanwhile
        backend_options = self._declare_parameters()
        self.get_logger().info(f'backend {self.backend_name}, task {self.task}')
        self._start_backend(backend_options)
        self.add_on_set_parameters_callback(self._on_parameters)

        self.busy = threading.Lock()          # one skill, reset or settle at a time
        self.active_goal = ''                 # the skill that holds `busy` ('' while none runs)
        events = ReentrantCallbackGroup()
        timers = MutuallyExclusiveCallbackGroup()
        self._publish_state_and_frames(timers)
        self._publish_cameras()
        self.perceived = None   # on the real arm: the world as perception last saw it
        self.task_pub = None
        if self.emulated:
            self._offer_the_scene(events, timers)
        else:
            self._follow_perception_and_the_planner(timers)
        self._refuse_a_second_arm(since=created)
        # after a reflex the arm takes no skill until someone decides it may go on (real arms only)
        self.recover_arm = getattr(self.backend, 'recover', None)
        if self.recover_arm is not None:
            self.create_service(Trigger, '~/recover', self.recover, callback_group=events)
        # Every goal is accepted and a malformed or concurrent one is then aborted with a message:
        # a rejected goal cannot tell the client why.
        self.action = ActionServer(self, ExecuteSkill, '~/execute_skill', self.execute_skill,
                                   goal_callback=lambda _g: GoalResponse.ACCEPT,
                                   cancel_callback=lambda _g: CancelResponse.ACCEPT, callback_group=events)
        self.tool_moves = ToolMoves(self, events)     # ~/move_tool: calibration's moves
        if self.emulated:
            self._set_the_first_scene()

    def _declare_parameters(self) -> dict:
        """Every parameter of the node but the scene services' (scene_services.py), with its
        default; returns the options of the backend the `backend` parameter names."""
        p = self.declare_parameter
        self.backend_name = p('backend', 'mujoco').value
        self.task = p('task', 'rod_in_box').value
        self.seed = int(p('seed', 0).value)
        self.state_rate = float(p('state_rate_hz', 20.0).value)
        self.camera_rate = float(p('camera_rate_hz', 2.0).value)
        self.publish_cameras = bool(p('publish_cameras', True).value)
        # emulation's cost: rendering both cameras through the sensor model (0.12 CPU s a
        # capture) is a quarter of the bridge's CPU in a collection. Off, no frame is rendered
        # while a skill runs (the one after it still is): for collections, where nothing looks
        # at the scene mid-skill
        self.render_during_skills = bool(p('render_during_skills', True).value)
        # false: no frame for a reset itself; the goal that follows it brings one (its task's
        # announcement): what ./mde collect sets, where every reset is followed by a goal
        self.render_after_reset = bool(p('render_after_reset', True).value)
        self.publish_arm_frames = bool(p('publish_arm_frames', True).value)
        emulation = {
            'real_time_factor': float(p('real_time_factor', 0.0).value),
            'camera_width': int(p('camera_width', 640).value),
            'camera_height': int(p('camera_height', 480).value),
            # emulation only: make the world differ from any plan (panda_emulation.emulator.DISTURBANCES); settable
            # at run time (`ros2 param set /panda_bridge disturbance first_drop_slips`), from the next reset on
            'disturbance': str(p('disturbance', 'none').value),
            # the emulated cameras' sensor model (panda_emulation/sensor_model.py): '' takes the world file's
            'sensor_model': str(p('sensor_model', '').value),
        }
        # the frankapy adapter (frankapy_adapter.py, in frankapy's ROS 1 environment) that holds the
        # FrankaArm: HOST:PORT or a Unix socket path (a bare name: in the temporary directory), $VARS expanded
        franka = {'adapter': str(p('frankapy_adapter', '127.0.0.1:47310').value)}
        # backend franky: the arm's FCI address; `lab`: the franky lab's on this ROS domain
        franky_address = str(p('franky_address', '').value)
        if franky_address == 'lab':
            from .franky_backend import lab_address
            franky_address = lab_address()
        # a motion not ended after this long is stopped as a fault; 0: franky.yaml's (the real arm's)
        franky: dict = {'address': franky_address,
                        'motion_timeout_s': float(p('franky_motion_timeout_s', 0.0).value)}
        options: dict[str, dict] = {'mujoco': emulation, 'franky': franky}
        return options.get(self.backend_name, franka)

    def _start_backend(self, options: dict) -> None:
        try:
            self.backend = make_backend(self.backend_name, task=self.task, **options)
        except (RuntimeError, ValueError) as exc:  # frankapy missing, unknown backend: one line, no traceback
            raise SystemExit(f'panda_bridge: cannot start the {self.backend_name} backend: {exc}') from None
        self.emulated = self.backend.emulated

    def _publish_state_and_frames(self, timers) -> None:
        """The robot state, the joint states and the arm's link frames at state_rate_hz (and the
        true state, emulated)."""
        self.robot_state_pub = self.create_publisher(ros_convert.WorldStateMsg, '~/robot_state', 10)
        self.joint_pub = self.create_publisher(JointState, 'joint_states', 10)
        self.true_state_pub = self.create_publisher(ros_convert.WorldStateMsg, '~/true_state', 10) if self.emulated else None
        # the links from the joint states, the same kinematics for either backend
        self.arm_frames: ArmFrames | None = None
        if self.publish_arm_frames:
            try:
                self.arm_frames = ArmFrames()
            except RuntimeError as exc:   # the Panda's MJCF (gymnasium-robotics) missing: the arm still works
                self.get_logger().warn(f'no arm frames on /tf: {exc}')
        self.tf_pub = self.create_publisher(TFMessage, 'tf', 100) if self.arm_frames is not None else None
        self.create_timer(1.0 / max(self.state_rate, 0.1), self.publish_state, callback_group=timers)

    def _publish_cameras(self) -> None:
        """The emulated cameras' frames (started with the first scene)."""
        self.cameras: CameraFeed | None = None
        if self.emulated and self.publish_cameras:
            self.cameras = CameraFeed(self, self.backend, list(CAMERAS), self.robot_state_pub, rate_hz=self.camera_rate,
                                      quiet=lambda: bool(self.active_goal) and not self.render_during_skills)

    def _offer_the_scene(self, events, timers) -> None:
        """Emulated: the scene's task announced, its services (reset, settle), and a frame at the
        start of each planning goal."""
        self.task_pub = self.create_publisher(String, '~/task', LATCHED)
        self.scene_services = SceneServices(self, events)
        if self.cameras is not None:
            # a planning goal starts (the planner announces its task, then waits for a state
            # perceived after that): a frame now, so no goal waits for the periodic one, and
            # a collection can run with camera_rate_hz low
            cameras = self.cameras
            self.create_subscription(String, 'mde_planner/task', lambda _m: cameras.request(), LATCHED,
                                     callback_group=timers)

    def _follow_perception_and_the_planner(self, timers) -> None:
        """The real arm: the world as perception sees it (for checking the skills' targets), and
        the task of the planner's goal (no reset on a real cell says it)."""
        self.create_subscription(ros_convert.WorldStateMsg, 'perception/world_state',
                                 lambda m: setattr(self, 'perceived', m), 2, callback_group=timers)
        self.create_subscription(String, 'mde_planner/task', self.on_planner_task, LATCHED, callback_group=timers)

    def _set_the_first_scene(self) -> None:
        """Emulated: the start state of the task and seed parameters, announced, and the cameras
        started on it."""
        state = self.backend.reset(self.task, self.seed)
        self.get_logger().info(f'scene {self.task} reset with seed {self.seed}: {describe(state)}')
        self.announce_task(self.task)
        if self.cameras is not None:
            self.cameras.start()

    def announce_task(self, task: str) -> None:
        """The scene's task from now on, sent on ~/task (emulated): at start and after every reset,
        before the scene's first frame."""
        self.task = task
        assert self.task_pub is not None    # made for an emulated arm, the only one with a scene to announce
        self.task_pub.publish(String(data=task))
        # every subscriber (perception) holds the announcement before the new scene's first frame
        # is even rendered: a frame must not reach perception ahead of the scene it shows
        if not self.task_pub.wait_for_all_acked(Duration(seconds=ANNOUNCE_ACK_S)):
            self.get_logger().warn(f'{task}: the scene announcement was not acknowledged by every subscriber '
                                   f'within {ANNOUNCE_ACK_S:g} s; frames go out anyway')

    def _on_parameters(self, params):
        from rcl_interfaces.msg import SetParametersResult
        for prm in params:
            if prm.name == 'disturbance':
                try:
                    self.backend.set_disturbance(str(prm.value))
                except ValueError as exc:
                    return SetParametersResult(successful=False, reason=str(exc))
                self.get_logger().info(f'disturbance {prm.value} from the next scene reset on')
            elif prm.name in ('render_during_skills', 'render_after_reset'):
                if not isinstance(prm.value, bool):
                    return SetParametersResult(successful=False, reason=f'{prm.name} is true or false')
                setattr(self, prm.name, prm.value)
            elif prm.name == 'real_time_factor':
                if not isinstance(prm.value, (int, float)) or isinstance(prm.value, bool) or not prm.value >= 0:
                    return SetParametersResult(successful=False, reason='real_time_factor is 0 or more '
                                                                        '(0: as fast as the physics runs; 1: real time)')
                try:
                    self.backend.set_real_time_factor(float(prm.value))
                except ValueError as exc:
                    return SetParametersResult(successful=False, reason=str(exc))
                self.get_logger().info(f'real_time_factor {float(prm.value):g}, from the running skill\'s next step on')
            elif prm.name == 'camera_rate_hz':
                if not isinstance(prm.value, (int, float)) or isinstance(prm.value, bool) or not prm.value >= 0:
                    return SetParametersResult(successful=False, reason='camera_rate_hz is a rate in Hz, 0 or more '
                                                                        '(0: frames only after resets, skills and goal starts)')
                self.camera_rate = float(prm.value)
                if self.cameras is not None:
                    self.cameras.rate_hz = self.camera_rate
                    self.cameras.request()   # the camera thread takes the new rate at once (with a frame)
        return SetParametersResult(successful=True)

    def recover(self, _req: Trigger.Request, res: Trigger.Response) -> Trigger.Response:
        """libfranka's automatic error recovery, the operator's explicit call after a fault."""
        if not self.busy.acquire(blocking=False):
            res.success, res.message = False, f'the arm is busy ({self.active_goal}): nothing to recover while it moves'
            return res
        try:
            assert self.recover_arm is not None   # the service exists only where the backend can recover
            why = self.recover_arm()
        finally:
            self.busy.release()
        res.success, res.message = not why, why or 'the arm recovered from its errors: it takes skills again'
        (self.get_logger().info if res.success else self.get_logger().warn)(f'recover: {res.message}')
        return res

    def on_planner_task(self, msg: String) -> None:
        """The planner's goal acts on this task: check the next skills against its objects."""
        set_task = getattr(self.backend, 'set_task', None)
        if set_task is None or msg.data.strip() == self.task:
            return
        try:
            set_task(msg.data.strip())
        except Exception as exc:   # an unknown task: keep the one we have, say why
            self.get_logger().warn(f'/mde_planner/task announced {msg.data!r}, which cannot be loaded ({exc}); '
                                   f'keeping {self.task}')
            return
        self.get_logger().info(f'skills now act on {msg.data.strip()} (announced by the planner)')
        self.task = msg.data.strip()

    def _refuse_a_second_arm(self, *, since: float) -> None:
        """Another graph's bridge on this domain would get this graph's skills: do not start."""
        found = self.arm_claim.earlier_claim(since=since)
        domain = self.context.get_domain_id()
        name = self.resolve_service_name('~/execute_skill')   # actions resolve as services do
        if isinstance(found, Claim):
            raise SystemExit(f'panda_bridge: another {name} server is running on ROS_DOMAIN_ID={domain} '
                             f'({found.describe()}, alive on {self.arm_claim.topic}): a second bridge there would '
                             f'take the other graph\'s resets and skills. Stop that graph, or start this one on a '
                             f'domain of its own (ROS_DOMAIN_ID=<n> ./mde up)')
        if found is False:
            self.get_logger().warn(f'a bridge\'s claim is still listed on {self.arm_claim.topic} (ROS_DOMAIN_ID={domain}) '
                                   f'but nothing holds it: the leftover of a bridge that died; starting')

    # --- state and cameras ------------------------------------------------------------------
    def publish_state(self) -> None:
        try:
            # one instant: the joint states and the arm's frames match the grasp frame of the same stamp
            state, (names, pos, vel) = self.backend.state_and_joint_state()
            stamp = self.get_clock().now().to_msg()
            robot = WorldState(state.ee_position, state.ee_quaternion, state.gripper_width, [])
            self.robot_state_pub.publish(ros_convert.state_to_msg(robot, stamp=stamp))
            if self.true_state_pub is not None:
                self.true_state_pub.publish(ros_convert.state_to_msg(state, stamp=stamp))
            js = JointState(name=list(names), position=[float(v) for v in pos], velocity=[float(v) for v in vel])
            js.header.stamp = stamp
            self.joint_pub.publish(js)
            if self.arm_frames is not None and self.tf_pub is not None:
                self.tf_pub.publish(arm_tf_message(self.arm_frames.transforms(names, pos), stamp))
        except Exception as exc:  # a failed read must not stop the timer
            if self.context.ok():  # at shutdown the publishers go first; nothing to report then
                self.get_logger().error(f'state publishing failed: {exc}', throttle_duration_sec=5.0)

    def after_event(self, *, render: bool = True) -> None:
        """A fresh state and fresh images after every reset and skill."""
        self.publish_state()
        if self.cameras is not None and render:
            self.cameras.request()

    # --- services and actions ---------------------------------------------------------------
    def execute_skill(self, handle) -> ExecuteSkill.Result:
        call = ros_convert.skill_from_msg(handle.request.skill)
        result = ExecuteSkill.Result()
        if not self.busy.acquire(blocking=False):
            result.success = False
            result.message = f'busy: {self.active_goal} is running; send one skill at a time'
            result.final_state = ros_convert.state_to_msg(self.backend.state())
            self.get_logger().warn(f'{call}: {result.message}')
            handle.abort()
            return result
        self.active_goal = str(call)
        self.get_logger().info(f'executing {call}')
        try:
            def feedback(phase: str, progress: float) -> None:
                if self.context.ok():  # at shutdown the action server goes first
                    handle.publish_feedback(ExecuteSkill.Feedback(phase=phase, progress=float(progress)))

            def should_cancel() -> bool:
                # a node shutting down stops the arm as a cancel would
                return handle.is_cancel_requested or not self.context.ok()

            perceived = ros_convert.state_from_msg(self.perceived) if self.perceived is not None else None
            out = self.backend.execute(call, feedback=feedback, should_cancel=should_cancel, state=perceived)
        except Exception as exc:
            self.get_logger().error(traceback.format_exc())
            out = None
            result.success, result.message = False, f'{call.skill} failed inside the bridge: {exc}'
            try:
                result.final_state = ros_convert.state_to_msg(self.backend.state())
            except Exception:  # the arm's state is unreadable too: the message says enough
                pass
        finally:
            self.active_goal = ''
            self.busy.release()
        if out is not None:
            result.success, result.message = bool(out.success), out.message
            result.final_state = ros_convert.state_to_msg(out.final_state, stamp=self.get_clock().now().to_msg())
            result.duration_s = float(out.duration_s)
            result.canceled = bool(out.canceled)
            result.outcome = str(out.outcome)
        if not self.context.ok():
            self.get_logger().info(f'{call.skill} stopped: the node is shutting down')
            return result
        self.after_event()
        if result.canceled:
            handle.canceled()
        elif result.success:
            handle.succeed()
        else:
            handle.abort()
        self.get_logger().info(f'{call.skill}: {"ok" if result.success else "failed"}: {result.message}')
        return result

    def close(self) -> None:
        if self.cameras is not None:
            self.cameras.close()
        close = getattr(self.backend, 'close', None)
        if close is not None:
            close()


def arm_tf_message(t: ArmTransforms, stamp) -> TFMessage:
    out = TFMessage()
    for parent, child, (x, y, z), (qw, qx, qy, qz) in zip(t.parents, t.children, t.positions.tolist(),
                                                           t.quaternions.tolist()):
        m = TransformStamped()
        m.header.stamp, m.header.frame_id, m.child_frame_id = stamp, parent, child
        tr, rot = m.transform.translation, m.transform.rotation
        tr.x, tr.y, tr.z = x, y, z
        rot.w, rot.x, rot.y, rot.z = qw, qx, qy, qz
        out.transforms.append(m)
    return out


def main() -> int:
    from mde_core.ros_runtime import run
    return run(PandaBridge, threads=6)
