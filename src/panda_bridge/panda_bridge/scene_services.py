"""The emulated scene's services of the panda_bridge node (emulation only): `~/reset_scene`, a
seeded start state of a task, and `~/settle_world`, the world run on with the arm still until every
rod is at rest (for evaluation: a skill ends when the arm is done, not when the world is).

A part of the node, not a node: it shares the node's backend, its one-skill-at-a-time lock and its
task announcement, and leaves the node's fresh state and frame after each call to the node. What
it uses of the node is the BridgeNode protocol below: the node imports this module, so this one
names what it needs instead of importing the node."""
from __future__ import annotations

import threading
import traceback
from typing import Any, Protocol

from mde_core.world import WorldState
from mde_interfaces.srv import ResetScene, SettleWorld

from mde_core import ros_convert

from .backends import ArmBackend

MAX_SETTLE_S = 10.0


class BridgeNode(Protocol):
    """The node the scene's services are part of (node.PandaBridge), as far as they use it."""
    backend: ArmBackend
    busy: threading.Lock        # one skill, reset or settle at a time
    active_goal: str            # the skill that holds `busy` ('' while none runs)
    task: str                   # the scene's task
    render_after_reset: bool    # whether a reset brings a frame of its own

    def announce_task(self, task: str) -> None:
        """The scene's task from now on, sent to whoever follows it."""
        ...

    def after_event(self, *, render: bool = True) -> None:
        """A fresh state (and frame) after a reset or a settle."""
        ...

    # rclpy.node.Node's, as far as used here
    def declare_parameter(self, name: str, value: Any) -> Any: ...
    def create_service(self, srv_type: Any, srv_name: str, callback: Any, *, callback_group: Any = None) -> Any: ...
    def get_clock(self) -> Any: ...
    def get_logger(self) -> Any: ...


class SceneServices:
    def __init__(self, node: BridgeNode, callback_group) -> None:
        self.node = node
        # how long settle_world runs the world at most by default (simulated s), and the speed
        # under which every rod counts as at rest (m/s): a rod dropped from 0.3 m is at rest (its
        # corner 0.1 mm into the floor) within 1 s; one leaning on a rim creeps down it on MuJoCo's
        # soft contact at a few mm/s, where static friction would hold a real one
        self.settle_s = float(node.declare_parameter('settle_s', 3.0).value)
        self.settle_speed = float(node.declare_parameter('settle_speed', 0.01).value)
        node.create_service(ResetScene, '~/reset_scene', self.reset_scene, callback_group=callback_group)
        node.create_service(SettleWorld, '~/settle_world', self.settle_world, callback_group=callback_group)

    def reset_scene(self, req: ResetScene.Request, res: ResetScene.Response) -> ResetScene.Response:
        n = self.node
        if not n.busy.acquire(blocking=False):
            res.success, res.message = False, f'cannot reset while a skill runs ({n.active_goal})'
            return res
        try:
            task = req.task or n.task
            state = n.backend.reset(task, int(req.seed))
            # announced on every reset (a same-task reset moves the rods too), before the
            # reset's first frame is rendered (after_event below)
            n.announce_task(task)
            res.success, res.message = True, f'{task} reset with seed {req.seed}'
            res.true_state = ros_convert.state_to_msg(state, stamp=n.get_clock().now().to_msg())
            n.get_logger().info(f'{res.message}: {describe(state)}')
        except ValueError as exc:
            res.success, res.message = False, str(exc)
            n.get_logger().warn(f'reset refused: {exc}')
        except Exception as exc:
            res.success, res.message = False, f'reset failed: {exc}'
            n.get_logger().error(traceback.format_exc())
        finally:
            n.busy.release()
        n.after_event(render=n.render_after_reset)
        return res

    def settle_world(self, req: SettleWorld.Request, res: SettleWorld.Response) -> SettleWorld.Response:
        n = self.node
        duration = float(req.duration_s) or self.settle_s
        if not 0.0 < duration <= MAX_SETTLE_S:   # nan fails too
            res.success, res.message = False, (f'duration_s {req.duration_s} is not a time to settle: 0 (the '
                                               f'settle_s parameter, {self.settle_s:g} s) or up to {MAX_SETTLE_S:g} s')
            return res
        if not n.busy.acquire(blocking=False):
            res.success, res.message = False, f'cannot settle the world while a skill runs ({n.active_goal})'
            return res
        try:
            t0 = n.backend.state().sim_time
            state = n.backend.settle(duration, still_speed=self.settle_speed)
            ran = state.sim_time - t0
            res.success = True
            res.message = (f'the world ran {ran:.2f} s with the arm still: '
                           + (f'every rod at rest (slower than {self.settle_speed:g} m/s)' if ran < duration - 1e-6
                              else f'not every rod at rest after {duration:g} s'))
            res.true_state = ros_convert.state_to_msg(state, stamp=n.get_clock().now().to_msg())
        except Exception as exc:
            res.success, res.message = False, f'settling failed: {exc}'
            n.get_logger().error(traceback.format_exc())
        finally:
            n.busy.release()
        n.after_event()
        return res


def describe(state: WorldState) -> str:
    """One line of where each object of a scene is (the log of a reset)."""
    parts = []
    for o in state.objects:
        parts.append(f'{o.name} at ({o.position[0]:.3f}, {o.position[1]:.3f}, {o.position[2]:.3f})'
                     + (f' opening {o.joint_position:.3f}' if o.kind == 'drawer' else ''))
    return ', '.join(parts)
