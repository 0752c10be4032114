"""The bridge's ~/move_tool action (mde_interfaces/MoveTool): the grasp frame to any pose along a
straight line with the hand empty, for calibration (`./mde calibrate --cell`), on whatever backend
the bridge drives (ArmBackend.move_tool). One goal at a time, and never beside a skill: it takes
the bridge's `busy` lock as a skill does. A thin adapter over the backend; the checks (a held rod,
the reach, the walls) are the backend's."""
from __future__ import annotations

import time
import traceback
from typing import Any

from mde_interfaces.action import MoveTool
from rclpy.action import ActionServer, CancelResponse, GoalResponse

from mde_core import ros_convert


class ToolMoves:
    def __init__(self, node: Any, callback_group: Any) -> None:
        self.node = node
        self.action = ActionServer(node, MoveTool, '~/move_tool', self.move_tool,
                                   goal_callback=lambda _g: GoalResponse.ACCEPT,
                                   cancel_callback=lambda _g: CancelResponse.ACCEPT, callback_group=callback_group)

    def move_tool(self, handle) -> MoveTool.Result:
        """The grasp frame to a pose, the hand empty (ArmBackend.move_tool): calibration's moves."""
        position, quaternion = ros_convert.pose_from_msg(handle.request.pose)
        speed = float(handle.request.speed)
        result = MoveTool.Result()
        if not self.node.busy.acquire(blocking=False):
            result.success, result.outcome = False, 'refused'
            result.message = f'busy: {self.node.active_goal} is running; move_tool waits for nothing, send it when the arm is idle'
            self.node.get_logger().warn(f'move_tool: {result.message}')
            handle.abort()
            return result
        self.node.active_goal = 'move_tool'
        target = f'({position[0]:.3f}, {position[1]:.3f}, {position[2]:.3f})'
        self.node.get_logger().info(f'move_tool to {target}')
        last = [0.0]
        try:
            def feedback(progress: float) -> None:
                now = time.monotonic()
                if not self.node.context.ok() or now - last[0] < 0.1:
                    return
                last[0] = now
                fb = MoveTool.Feedback(progress=float(progress))
                try:
                    s = self.node.backend.state()
                    fb.current_pose = ros_convert.pose_to_msg(s.ee_position, s.ee_quaternion)
                except Exception:   # a state that cannot be read now: the progress alone
                    pass
                handle.publish_feedback(fb)

            def should_cancel() -> bool:
                return handle.is_cancel_requested or not self.node.context.ok()

            if speed < 0 or speed != speed:
                from .arm import ToolMove
                out = ToolMove(False, f'move_tool: speed {speed} m/s; 0 (the default) or more', self.node.backend.state(),
                               outcome='refused')
            else:
                out = self.node.backend.move_tool(position, quaternion, speed=speed, feedback=feedback, should_cancel=should_cancel)
        except Exception as exc:
            self.node.get_logger().error(traceback.format_exc())
            result.success, result.outcome, result.message = False, 'fault', f'move_tool failed inside the bridge: {exc}'
            out = None
        finally:
            self.node.active_goal = ''
            self.node.busy.release()
        if out is not None:
            result.success, result.message, result.outcome = bool(out.success), out.message, out.outcome
            result.duration_s = float(out.duration_s)
            result.final_pose = ros_convert.pose_to_msg(out.final_state.ee_position, out.final_state.ee_quaternion)
        if not self.node.context.ok():
            return result
        self.node.after_event()
        if result.outcome == 'canceled':
            handle.canceled()
        elif result.success:
            handle.succeed()
        else:
            handle.abort()
        self.node.get_logger().info(f'move_tool to {target}: {"ok" if result.success else "failed"}: {result.message}')
        return result
