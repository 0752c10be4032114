"""`calibration_publisher` node: a cell's camera calibration file on `/tf_static`, as a lab's
static transform publisher would send it, so that perception (`camera_poses: tf`), viz and
Foxglove all read the cameras' poses from one place.

Each camera's entry (calibration.py) becomes one transform to its optical frame,
`<camera><frame_suffix>` (realsense2_camera's `<camera>_color_optical_frame` by default, the
frame_id its colour images carry): a fixed camera (mount `world`) from `world_frame`, a wrist
camera (mount `grasp`, the hand-eye transform) from `grasp_frame`, the Panda's `panda_hand_tcp`.
Sent once, latched (transient local, reliable): a subscriber that comes later still gets it.
A file that cannot be used stops the node with one line.
"""
from __future__ import annotations

from geometry_msgs.msg import TransformStamped
from mde_core.geometry import quat_from_matrix
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from tf2_msgs.msg import TFMessage

from .calibration import Calibration, CalibrationError


def calibration_transforms(calibration: Calibration, *, world_frame: str = 'world', grasp_frame: str = 'panda_hand_tcp',
                           frame_suffix: str = '_color_optical_frame') -> list[tuple[str, str, list[float], list[float]]]:
    """(parent, child, position, quaternion w x y z) of each camera's optical frame."""
    out = []
    for name, mount in calibration.cameras.items():
        parent = world_frame if mount.mount == 'world' else grasp_frame
        out.append((parent, f'{name}{frame_suffix}', [float(v) for v in mount.position],
                    [float(v) for v in quat_from_matrix(mount.rotation)]))
    return out


class CalibrationPublisher(Node):
    def __init__(self) -> None:
        super().__init__('calibration_publisher')
        p = self.declare_parameter
        path = str(p('calibration_file', 'config/calibration/emulated.yaml').value)
        world_frame = str(p('world_frame', 'world').value)
        grasp_frame = str(p('grasp_frame', 'panda_hand_tcp').value)
        suffix = str(p('frame_suffix', '_color_optical_frame').value)
        try:
            calibration = Calibration.load(path)
        except CalibrationError as exc:
            raise SystemExit(f'calibration_publisher: {exc}') from None
        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.pub = self.create_publisher(TFMessage, 'tf_static', latched)
        msg = TFMessage()
        stamp = self.get_clock().now().to_msg()
        for parent, child, (x, y, z), (qw, qx, qy, qz) in calibration_transforms(
                calibration, world_frame=world_frame, grasp_frame=grasp_frame, frame_suffix=suffix):
            t = TransformStamped()
            t.header.stamp, t.header.frame_id, t.child_frame_id = stamp, parent, child
            t.transform.translation.x, t.transform.translation.y, t.transform.translation.z = x, y, z
            r = t.transform.rotation
            r.w, r.x, r.y, r.z = qw, qx, qy, qz
            msg.transforms.append(t)
            self.get_logger().info(f'{parent} -> {child} from {path}')
        self.pub.publish(msg)


def main() -> int:
    from mde_core.ros_runtime import run
    return run(CalibrationPublisher)
