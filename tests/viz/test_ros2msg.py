"""The ros2msg schemas the Foxglove node advertises: complete, each dependency once, and enough for
an independent decoder (mcap_ros2's, from the text alone) to read rclpy's CDR bytes."""
import pytest
from mde_viz.ros2msg import SEPARATOR, SchemaError, field_types, schema_text

pytest.importorskip('rclpy')


def deps(text):
    return [line[5:] for line in text.splitlines() if line.startswith('MSG: ')]


def test_marker_array_schema_lists_every_dependency_once():
    text = schema_text('visualization_msgs/msg/MarkerArray')
    d = deps(text)
    assert len(d) == len(set(d))
    for need in ('visualization_msgs/Marker', 'std_msgs/Header', 'geometry_msgs/Pose', 'geometry_msgs/Point',
                 'std_msgs/ColorRGBA', 'builtin_interfaces/Duration', 'builtin_interfaces/Time',
                 'sensor_msgs/CompressedImage', 'visualization_msgs/MeshFile', 'visualization_msgs/UVCoordinate'):
        assert need in d
    assert text.count(SEPARATOR) == len(d)


def test_field_types_skip_constants_bounds_and_primitives():
    text = 'uint8 ARROW=0\nint32 A = 3\nstring<=10 name\nfloat64[3] v\nPoint[<=4] pts\ngeometry_msgs/Pose pose  # c\nHeader h\n'
    assert field_types(text, 'geometry_msgs') == [('geometry_msgs', 'Point'), ('geometry_msgs', 'Pose'), ('std_msgs', 'Header')]


def test_unknown_type_is_a_clear_error():
    with pytest.raises(SchemaError, match='no definition of nope_msgs/msg/Thing'):
        schema_text('nope_msgs/msg/Thing')


@pytest.mark.parametrize('type_name', ['mde_interfaces/msg/WorldState', 'tf2_msgs/msg/TFMessage',
                                       'visualization_msgs/msg/MarkerArray',
                                       'mde_interfaces/action/PlanTask_FeedbackMessage'])
def test_an_independent_decoder_reads_rclpy_bytes_with_the_schema(type_name):
    from mcap_ros2._dynamic import generate_dynamic
    from mde_viz.foxglove_node import _import_type
    from rclpy.serialization import serialize_message
    cls = _import_type(type_name)
    msg = cls()
    if type_name.endswith('WorldState'):
        from mde_interfaces.msg import ObjectState
        msg.objects = [ObjectState(name='rod_0', kind='rod')]
        msg.objects[0].pose.position.x = 0.47
        msg.gripper_width = 0.05
    elif type_name.endswith('FeedbackMessage'):
        msg.feedback.phase, msg.feedback.expansions = 'planning', 12
    name, text = type_name, schema_text(type_name)
    if 'action/' in type_name:
        # mcap_ros2's vendored rosidl parser takes only CamelCase names, and rosidl's derived action
        # types (PlanTask_FeedbackMessage, PlanTask_Feedback) have an underscore: rename for it alone
        name = type_name.replace('_', '')
        text = text.replace('PlanTask_Feedback', 'PlanTaskFeedback')
    decoded = generate_dynamic(name, text)[name](serialize_message(msg))
    if type_name.endswith('WorldState'):
        assert decoded.objects[0].name == 'rod_0' and decoded.objects[0].pose.position.x == 0.47
        assert decoded.gripper_width == 0.05
    elif type_name.endswith('FeedbackMessage'):
        assert decoded.feedback.phase == 'planning' and decoded.feedback.expansions == 12
