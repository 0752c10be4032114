"""tf2_msgs, rebuilt in ros_ws from its published definition, has the real type hashes: other ROS
tools (RViz, Foxglove, a system Jazzy) accept /tf and /tf_static from this graph only then."""
import json
import os
import pathlib

import pytest

# published by ROS 2 Jazzy (rosidl's type description hashes of ros2/geometry2's tf2_msgs)
PUBLISHED = {
    'TFMessage': 'RIHS01_e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087',
    'TF2Error': 'RIHS01_db2485e7d6a0ec75bf087e058ee45df682acc3a621ca7780503d10aac141809a',
}


def _installed(name):
    for prefix in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep):
        f = pathlib.Path(prefix) / 'share' / 'tf2_msgs' / 'msg' / f'{name}.json'
        if f.is_file():
            return json.loads(f.read_text())
    pytest.fail(f'tf2_msgs/msg/{name}.json is not installed: run ./mde setup')


@pytest.mark.parametrize('name', sorted(PUBLISHED))
def test_type_hash_is_the_published_one(name):
    doc = _installed(name)
    assert doc['type_hashes'][0]['type_name'] == f'tf2_msgs/msg/{name}'
    assert doc['type_hashes'][0]['hash_string'] == PUBLISHED[name]


def test_rosbags_jazzy_typestore_agrees():
    """A second, independent computation of the same hash from rosbags' copy of the Jazzy types."""
    from rosbags.typesys import Stores, get_typestore
    store = get_typestore(Stores.ROS2_JAZZY)
    for name, published in PUBLISHED.items():
        assert store.hash_rihs01(f'tf2_msgs/msg/{name}') == published


def test_tfmessage_round_trips_through_cdr():
    pytest.importorskip('rclpy')
    from geometry_msgs.msg import TransformStamped
    from rclpy.serialization import deserialize_message, serialize_message
    from tf2_msgs.msg import TFMessage
    t = TransformStamped(child_frame_id='rod_0')
    t.header.frame_id = 'world'
    t.transform.translation.x = 0.5
    back = deserialize_message(serialize_message(TFMessage(transforms=[t])), TFMessage)
    assert back.transforms[0].child_frame_id == 'rod_0' and back.transforms[0].transform.translation.x == 0.5
