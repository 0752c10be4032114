"""The committed Foxglove layout is the one foxglove_layout.py builds, and it names the graph's topics."""
import json

from mde_viz import foxglove_layout
from mdecli.launcher import ROOT

LAYOUT = ROOT / 'config' / 'foxglove' / 'mde_layout.json'


def _strings(node):
    if isinstance(node, dict):
        for v in node.values():
            yield from _strings(v)
        yield from node
    elif isinstance(node, list):
        for v in node:
            yield from _strings(v)
    elif isinstance(node, str):
        yield node


def test_committed_layout_is_the_generated_one():
    assert json.loads(LAYOUT.read_text()) == json.loads(foxglove_layout.layout_json())


def test_layout_shows_scene_search_both_cameras_and_the_planner_feedback():
    doc = json.loads(LAYOUT.read_text())
    topics = {s for s in _strings(doc) if s.startswith('/')}
    assert topics == {'/mde/scene', '/mde_planner/search', '/overhead_camera/image_raw', '/overhead_camera/camera_info',
                      '/hand_camera/image_raw', '/hand_camera/camera_info', '/perception/world_state',
                      '/mde_planner/plan_task/_action/feedback'}
    panels = [s for s in _strings(doc)]
    assert 'ThreeDee' in panels and panels.count('Image') == 2 and panels.count('RawMessages') == 2


def test_the_hardware_layout_shows_the_camera_drivers_topics():
    hardware = ROOT / 'config' / 'foxglove' / 'mde_layout_hardware.json'
    doc = json.loads(hardware.read_text())
    assert doc == json.loads(foxglove_layout.layout_json(hardware=True))
    topics = {s for s in _strings(doc) if s.startswith('/')}
    for cam in ('overhead_camera', 'hand_camera'):
        assert {f'/camera/{cam}/color/image_raw', f'/camera/{cam}/color/camera_info'} <= topics
        assert f'/{cam}/image_raw' not in topics
