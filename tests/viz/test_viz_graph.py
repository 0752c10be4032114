"""The viz node after a real goal (the emulated arm, perception, the model services, the planner,
viz and foxglove, each its own process): the search markers on /mde_planner/search are the goal's
record, its PNG lies beside the record, the scene carries the plan coloured by model, and the
Foxglove server serves the planner's feedback with its action schema."""
from __future__ import annotations

import json
import pathlib
import threading
import time

import pytest

from mde_viz import markers as viz
from mdecli.launcher import NodeSpec

from .foxglove_client import FoxgloveClient
from .test_foxglove_graph import free_port, wait_for

pytestmark = [pytest.mark.graph, pytest.mark.slow]
TASK = 'rod_in_drawer'


def nodes(records: pathlib.Path, port: int) -> list[NodeSpec]:
    models = [NodeSpec(name=m, package='mde_models', executable='model_service', namespace='models',
                       params_file='config/params/models.yaml', services=[f'/models/{m}/predict'])
              for m in ('analytical_pick_place', 'analytical_drawer', 'simulator')]
    return [
        NodeSpec(name='panda_bridge', package='panda_bridge', executable='bridge',
                 params_file='config/params/panda_bridge.yaml', parameters={'task': TASK},
                 services=['/panda_bridge/reset_scene']),
        NodeSpec(name='perception', package='mde_perception', executable='perception',
                 params_file='config/params/perception.yaml', parameters={'task': TASK},
                 topics=['/perception/world_state']),
        *models,
        NodeSpec(name='mde_planner', package='mde_planner', executable='planner', params_file='config/params/planner.yaml',
                 parameters={'preconditions': 'rule_oracle', 'record_dir': str(records), 'state_timeout_s': 5.0},
                 actions=['/mde_planner/plan_task']),
        NodeSpec(name='viz', package='mde_viz', executable='viz', params_file='config/params/viz.yaml',
                 parameters={'picture_dir': str(records)}, topics=['/mde/scene']),
        NodeSpec(name='foxglove', package='mde_viz', executable='foxglove', params_file='config/params/foxglove.yaml',
                 parameters={'port': port, 'discovery_period_s': 0.5}),
    ]


def test_a_goal_is_drawn_as_search_markers_a_png_and_the_plan_in_the_scene(tmp_path, ros_node):
    from mde_planner.client import PlannerClient
    from panda_bridge.client import BridgeClient
    from rclpy.qos import DurabilityPolicy, QoSProfile
    from visualization_msgs.msg import MarkerArray

    from mdecli.launcher import Launcher, StackSpec
    port = free_port()
    search, scenes, lock = [], [], threading.Lock()
    ros_node.create_subscription(MarkerArray, '/mde_planner/search', lambda m: search.append(m),
                                 QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL))

    def keep_scene(m):
        with lock:
            scenes.append(m)
    ros_node.create_subscription(MarkerArray, '/mde/scene', keep_scene, 10)
    with Launcher(StackSpec('viz', nodes(tmp_path, port), 180.0), out=print) as launcher:
        launcher.wait_ready(180.0)
        with BridgeClient(node_name='viz_test_arm') as arm, PlannerClient(node_name='viz_test') as planner, \
                FoxgloveClient(f'ws://127.0.0.1:{port}') as fx:
            arm.reset(TASK, 3)
            time.sleep(1.0)
            outcome = planner.plan(TASK, method='multi_queue', seed=3, execute=False, timeout_s=120.0)
            assert outcome.plan_found, outcome.message
            record = pathlib.Path(outcome.search_record)
            doc = json.loads(record.read_text())
            wait_for(lambda: bool(search), 20.0, 'no markers on /mde_planner/search after the goal')
            wait_for(lambda: record.with_suffix('.png').is_file(), 30.0, 'no PNG beside the search record')
            feedback = fx.channel('/mde_planner/plan_task/_action/feedback')
            assert feedback['schemaName'] == 'mde_interfaces/action/PlanTask_FeedbackMessage'
            assert 'string phase' in feedback['schema'] and 'MSG: unique_identifier_msgs/UUID' in feedback['schema']

        nodes_marker = next(m for m in search[-1].markers if m.ns == 'search/nodes')
        assert len(nodes_marker.points) == len(doc['graph']['nodes'])
        edges = [m for m in search[-1].markers if m.ns == 'search/edges']
        assert sum(len(m.points) for m in edges) == 2 * (len(doc['graph']['nodes']) - 1)
        plan_marker = next(m for m in search[-1].markers if m.ns == 'search/plan')
        assert len(plan_marker.points) == len(outcome.plan) + 1
        assert record.with_suffix('.png').read_bytes()[:4] == b'\x89PNG'

        # the scene after the goal carries the plan: one labelled step per planned skill, in its model's colour
        def planned_scene():
            with lock:
                for m in reversed(scenes):
                    labels = [x for x in m.markers if x.ns == 'plan/labels']
                    if labels:
                        return labels
            return None
        wait_for(lambda: planned_scene() is not None, 10.0, 'no plan markers on /mde/scene after the goal')
        labels = sorted(planned_scene(), key=lambda x: x.id)
        assert [x.text for x in labels] == [f'{k}. {c.skill} ({m})' for k, (c, m) in
                                            enumerate(zip(outcome.plan, outcome.plan_models), 1)]
        for x, model in zip(labels, outcome.plan_models):
            assert (x.color.r, x.color.g, x.color.b) == pytest.approx(viz.model_colour(model)[:3])
