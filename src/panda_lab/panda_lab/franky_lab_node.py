"""`franky_lab` node: the franky lab, a cell whose arm is reached over libfranka's protocol.

The simulated lab's node (lab_node.py: RealSense-style camera drivers, /lab/reset_scene,
/lab/true_state, /lab/fault) around another world: the task's scene on franky-sim's MuJoCo FR3
(franky_world.py), served on a loopback address of this ROS domain (panda_bridge.franky_backend.
lab_address, or the `address` parameter), where the bridge's franky backend connects as to a real arm.
One scene per process: franky-sim compiles its world once, so /lab/reset_scene refuses another task
(start a lab with `task:=rod_in_drawer` for that one).

It also reports how well it keeps real time, which a real arm never has to:
    /lab/real_time   std_msgs/String   once a second: "factor 0.98 late_cycles 12 motion_cycles 5400
                                       cycles_without_command 3 reflexes 0"
and warns when the factor falls below 0.9: the world then runs slower than the wall clock (it
never skips physics), and the arm's motions take longer than they would on the real arm.
"""
from __future__ import annotations

from std_msgs.msg import String

from .franky_world import FrankySimWorld, LabError
from .lab_node import LabNode

SLOW = 0.9


class FrankyLabNode(LabNode):
    def __init__(self) -> None:
        super().__init__('lab')
        self.real_time_pub = self.create_publisher(String, '/lab/real_time', 10)
        self.create_timer(1.0, self.report_real_time)

    def _start_cell(self, task: str, seed: int) -> str:
        from panda_bridge.franky_backend import lab_address
        p = self.declare_parameter
        address = str(p('address', '').value) or lab_address()
        try:
            self.world = FrankySimWorld(task, sensor_model=str(p('sensor_model', '').value),
                                        camera_width=int(p('camera_width', 640).value),
                                        camera_height=int(p('camera_height', 480).value),
                                        hostname=address, real_time_factor=float(p('real_time_factor', 1.0).value))
        except LabError as exc:
            raise SystemExit(f'franky_lab: {exc}') from None
        self.world.reset(seed)
        return f'franky-sim FR3 on {self.world.address} (libfranka protocol, 1 kHz)'

    def _reset_cell(self, task: str, seed: int):
        try:
            return self.world.reset(seed, task)
        except LabError as exc:
            raise RuntimeError(str(exc)) from None

    def _inject_reflex(self, fraction: float) -> None:
        self.world.inject_reflex(fraction)

    def _close_cell(self) -> None:
        self.world.close()

    def report_real_time(self) -> None:
        rt = self.world.real_time()
        self.real_time_pub.publish(String(data=(
            f'factor {rt.factor:.3f} late_cycles {rt.late_cycles} motion_cycles {rt.motion_cycles} '
            f'cycles_without_command {rt.cycles_without_command} reflexes {rt.reflexes}')))
        if 0 < rt.factor < SLOW:
            self.get_logger().warn(f'the simulated FR3 keeps {rt.factor:.2f} of real time: its world runs slower '
                                   f'than the clock, and motions take longer than on the real arm',
                                   throttle_duration_sec=10.0)


def main() -> int:
    from mde_core.ros_runtime import run
    return run(FrankyLabNode, threads=4)
