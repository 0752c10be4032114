"""The Foxglove server in a real graph (the emulated arm, perception, viz and foxglove, each its own
process), seen through an independent client of the protocol (foxglove_client.py): the scene markers,
the overhead image, its camera info and /tf_static decode with the schemas the server advertised,
and they match the graph: the rod markers are where perception put the rods, and that spot of the
image, projected through the advertised camera frame and intrinsics, shows the rod's red paint."""
from __future__ import annotations

import socket
import struct
import threading
import time

import numpy as np
import pytest
from mde_core.geometry import quat_to_matrix

from mdecli.launcher import NodeSpec

from .foxglove_client import SUBPROTOCOLS, FoxgloveClient

pytestmark = [pytest.mark.graph]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(('127.0.0.1', 0))
        return s.getsockname()[1]


def nodes(port: int) -> list[NodeSpec]:
    return [
        NodeSpec(name='panda_bridge', package='panda_bridge', executable='bridge',
                 params_file='config/params/panda_bridge.yaml', parameters={'task': 'rod_in_box', 'seed': 4},
                 services=['/panda_bridge/reset_scene'], topics=['/overhead_camera/image_raw']),
        NodeSpec(name='perception', package='mde_perception', executable='perception',
                 params_file='config/params/perception.yaml', parameters={'task': 'rod_in_box'},
                 topics=['/perception/world_state']),
        NodeSpec(name='viz', package='mde_viz', executable='viz', params_file='config/params/viz.yaml',
                 topics=['/mde/scene', '/tf_static']),
        NodeSpec(name='foxglove', package='mde_viz', executable='foxglove',
                 params_file='config/params/foxglove.yaml', parameters={'port': port, 'discovery_period_s': 0.5}),
    ]


@pytest.fixture(scope='module')
def graph():
    from mdecli.launcher import Launcher, StackSpec
    port = free_port()
    with Launcher(StackSpec('foxglove', nodes(port), 120.0), out=print) as launcher:
        launcher.wait_ready(120.0)
        yield port


def wait_for(predicate, timeout: float, what: str) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return
        time.sleep(0.1)
    pytest.fail(f'{what} within {timeout} s')


def seen(state) -> bool:
    """Every rod of a perceived state placed from what the overhead camera showed of it."""
    rods = [o for o in state.objects if o.kind == 'rod']
    from mde_perception.pipeline import PerceptionConfig
    return bool(rods) and all(o.confidence >= PerceptionConfig().conf_consistent for o in rods)


def test_scene_markers_and_the_overhead_image_over_foxglove_match_the_graph(graph, ros_node):
    from mde_interfaces.msg import WorldState
    perceived, lock = {}, threading.Lock()

    def keep(m):
        with lock:
            perceived[(m.header.stamp.sec, m.header.stamp.nanosec)] = m
    ros_node.create_subscription(WorldState, '/perception/world_state', keep, 50)
    # nobody asked for the scene yet: the server holds no ROS subscription on it
    assert ros_node.count_subscribers('/mde/scene') == 0

    with FoxgloveClient(f'ws://127.0.0.1:{graph}') as fx:
        assert fx.subprotocol in SUBPROTOCOLS
        scene_ch = fx.channel('/mde/scene')
        image_ch = fx.channel('/overhead_camera/image_raw')
        info_ch = fx.channel('/overhead_camera/camera_info')
        tf_ch = fx.channel('/tf_static')
        assert (scene_ch['encoding'], scene_ch['schemaName'], scene_ch['schemaEncoding']) == \
            ('cdr', 'visualization_msgs/msg/MarkerArray', 'ros2msg')
        assert image_ch['schemaName'] == 'sensor_msgs/msg/Image'
        assert tf_ch['schemaName'] == 'tf2_msgs/msg/TFMessage'
        scene_sub, image_sub, info_sub, tf_sub = (fx.subscribe(c) for c in (scene_ch, image_ch, info_ch, tf_ch))
        wait_for(lambda: ros_node.count_subscribers('/mde/scene') == 1, 10.0,
                 'the server did not subscribe to /mde/scene when a client did')

        _, tf = next(fx.messages(tf_sub, 20.0))
        cam, = [t for t in tf.transforms if t.child_frame_id == 'overhead_camera_optical_frame']
        assert cam.header.frame_id == 'world'
        _, info = next(fx.messages(info_sub, 20.0))

        # a scene and an image of the same instant: perception stamps its state with the frame's stamp,
        # viz stamps the markers with the state's
        scenes, images, found = {}, {}, None
        deadline = time.monotonic() + 40.0
        while found is None and time.monotonic() < deadline:
            for sub, _, payload in fx.drain(0.5):
                # images are big: keyed by the stamp at the start of their CDR (encapsulation header,
                # then Header.stamp: int32 sec, uint32 nanosec), decoded only when one is used
                if sub == image_sub:
                    images[struct.unpack_from('<iI', payload, 4)] = payload
                elif sub == scene_sub:
                    msg = fx.decode(scene_ch['id'], payload)
                    head = msg.markers[0].header
                    scenes[(head.stamp.sec, head.stamp.nanosec)] = msg
            with lock:
                # only states whose rods were seen in their frame: before the first usable frame (its
                # camera_info not there yet, say) perception publishes placeholder poses at confidence 0
                common = [k for k in scenes if k in perceived and seen(perceived[k])]
            for k in reversed(common):
                # perception carries the frame's stamp through a float of seconds: equal to within 1 us
                frame = min(images, key=lambda i: abs((i[0] - k[0]) + 1e-9 * (i[1] - k[1])), default=None)
                if frame is not None and abs((frame[0] - k[0]) + 1e-9 * (frame[1] - k[1])) < 1e-6:
                    found = (k, frame)
                    break
        assert found is not None, (f'no scene, image and perceived state of one instant came through '
                                   f'({len(scenes)} scenes, {len(images)} images, {len(perceived)} states; last stamps: scene '
                                   f'{sorted(scenes)[-3:]}, image {sorted(images)[-3:]}, state {sorted(perceived)[-3:]})')
        arr, image, state = scenes[found[0]], fx.decode(image_ch['id'], images[found[1]]), perceived[found[0]]
        rods = [m for m in arr.markers if m.ns == 'perceived/rod']
        perceived_rods = [o for o in state.objects if o.kind == 'rod']
        assert len(rods) == len(perceived_rods) == 2
        for marker, obj in zip(rods, perceived_rods):
            assert marker.header.frame_id == 'world'
            assert (marker.pose.position.x, marker.pose.position.y, marker.pose.position.z) == \
                (obj.pose.position.x, obj.pose.position.y, obj.pose.position.z)
            assert (marker.scale.x, marker.scale.y, marker.scale.z) == (obj.size.x, obj.size.y, obj.size.z)
        assert image.header.frame_id == 'overhead_camera_optical_frame' and image.encoding == 'rgb8'
        assert (image.width, image.height) == (info.width, info.height)
        assert len(image.data) == image.height * image.step == image.height * image.width * 3

    # the rod_0 marker's centre, through the advertised frame and intrinsics, lands on red paint
    rod0 = next(o for o in perceived_rods if o.name == 'rod_0')
    p = np.array([rod0.pose.position.x, rod0.pose.position.y, rod0.pose.position.z])
    r = cam.transform.rotation
    rot = quat_to_matrix([r.w, r.x, r.y, r.z])
    t = cam.transform.translation
    x, y, z = rot.T @ (p - np.array([t.x, t.y, t.z]))
    k = np.asarray(info.k, dtype=float).reshape(3, 3)
    u, v = int(round(k[0, 0] * x / z + k[0, 2])), int(round(k[1, 1] * y / z + k[1, 2]))
    assert 2 <= u < image.width - 2 and 2 <= v < image.height - 2
    rgb = np.frombuffer(bytes(image.data), dtype=np.uint8).reshape(image.height, image.width, 3)
    patch = rgb[v - 1:v + 2, u - 1:u + 2].reshape(-1, 3).astype(int)
    red, green, blue = np.median(patch, axis=0)
    assert red > green + 60 and red > blue + 60, \
        f'pixel ({u}, {v}) under rod_0 (perceived at {p.round(4)}) is {red, green, blue}, not red'

    # the client is gone: so is the server's ROS subscription
    wait_for(lambda: ros_node.count_subscribers('/mde/scene') == 0, 10.0,
             'the server kept its subscription to /mde/scene after the client left')


def test_the_arms_links_on_tf_form_a_chain_from_world_to_the_grasp_frame(graph, ros_node):
    """The bridge publishes the Panda's links (panda_link0..8, panda_hand, fingers, panda_hand_tcp)
    on /tf with each joint state; walked from the TCP up, the chain reaches `world`, and its end is
    where viz puts `panda_grasp` (from the perceived state, whose ee pose is the bridge's robot state)."""
    from panda_bridge.arm_frames import ARM_FRAMES, TCP_FRAME
    from tf2_msgs.msg import TFMessage
    latest, lock = {}, threading.Lock()

    def keep(m):
        with lock:
            for t in m.transforms:
                latest[t.child_frame_id] = t
    ros_node.create_subscription(TFMessage, '/tf', keep, 100)
    wanted = set(ARM_FRAMES) | {viz_grasp_frame()}
    wait_for(lambda: wanted <= set(latest), 20.0, f'not every frame of {sorted(wanted)} on /tf')
    with lock:
        frames = dict(latest)
    for name in ARM_FRAMES:
        assert frames[name].header.frame_id == ARM_FRAMES[name][0], name

    def world_pose(frame):
        pos, rot, chain = np.zeros(3), np.eye(3), [frame]
        while frame != 'world':
            assert frame in frames, f'{frame} (on the chain {chain}) has no transform on /tf'
            t = frames[frame]
            q, p = t.transform.rotation, t.transform.translation
            r = quat_to_matrix([q.w, q.x, q.y, q.z])
            pos, rot = r @ pos + np.array([p.x, p.y, p.z]), r @ rot
            frame = t.header.frame_id
            chain.append(frame)
            assert len(chain) < 20, f'a loop on /tf: {chain}'
        return pos, rot, chain

    tcp_pos, tcp_rot, chain = world_pose(TCP_FRAME)
    assert chain == [TCP_FRAME, 'panda_hand', 'panda_link8'] + [f'panda_link{i}' for i in range(7, -1, -1)] + ['world']
    for finger in ('panda_leftfinger', 'panda_rightfinger'):
        assert world_pose(finger)[2][-1] == 'world'
    grasp_pos, grasp_rot, _ = world_pose(viz_grasp_frame())
    # the arm stands still at home here; 2 mm / 0.01 covers perception pairing an image with a robot
    # state a few milliseconds apart and the servos' creep
    assert np.abs(tcp_pos - grasp_pos).max() < 2e-3, (tcp_pos, grasp_pos)
    assert np.abs(tcp_rot - grasp_rot).max() < 1e-2
    assert tcp_rot[2, 2] < -0.99, 'the hand should point down at home'


def viz_grasp_frame() -> str:
    from mde_viz import markers as viz
    return viz.GRASP_FRAME
