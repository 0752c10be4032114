"""mde_perception: rod, box and drawer state from the overhead and in-hand cameras.

The algorithms here are plain Python (numpy, OpenCV); `node.py` adapts them to ROS.
Entry point: `PerceptionPipeline(task).update(overhead, hand, ee_position, ee_quaternion,
gripper_width) -> PerceptionResult(state, problems, sources)`.
"""
from .camera import CameraModel, CheckedFrame, Frame, check_frame
from .pipeline import PerceptionConfig, PerceptionPipeline, PerceptionResult

__all__ = ['CameraModel', 'CheckedFrame', 'Frame', 'check_frame', 'PerceptionConfig', 'PerceptionPipeline',
           'PerceptionResult']
