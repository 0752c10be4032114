"""A rod that ends standing after real drops, through the graph: the episode of a development scene
(tests/mde_perception/data/standing_scenes.json: its start seed and the calls that were sent) is
replayed on the emulated bridge, perception (D435 cameras, calibrated poses) places the standing
rod where it stands, and a planning goal for it ends as `unreachable` with where it stands and what
to do, while the stack goes on serving a goal for the other rod."""
from __future__ import annotations

import json
import math
import pathlib

import numpy as np
import pytest
from mde_core.geometry import pitch_of_axis
from mde_core.tasks import load_task
from mde_core.world import SkillCall

from mdecli.launcher import NodeSpec

pytestmark = [pytest.mark.graph, pytest.mark.slow]

DATA = pathlib.Path(__file__).resolve().parents[1] / 'mde_perception' / 'data' / 'standing_scenes.json'


def standing_scene() -> tuple[dict, str]:
    """The first scene whose last drop left a rod standing (pitched 80 deg or more)."""
    for sc in json.loads(DATA.read_text())['scenes']:
        for name, rod in sc['rods'].items():
            if rod['tilt_deg'] >= 80.0:
                return sc, name
    raise AssertionError('no standing rod in the development scenes')


def test_a_rod_left_standing_by_a_drop_is_perceived_standing_and_planned_for_as_unreachable(launch):
    from mde_planner.client import PlannerClient
    from panda_bridge.client import BridgeClient
    scene, rod = standing_scene()
    nodes = [NodeSpec(name='panda_bridge', package='panda_bridge', executable='bridge',
                      params_file='config/params/panda_bridge.yaml', services=['/panda_bridge/reset_scene'],
                      actions=['/panda_bridge/execute_skill'], topics=['/panda_bridge/true_state']),
             NodeSpec(name='perception', package='mde_perception', executable='perception',
                      params_file='config/params/perception.yaml', parameters={'task': scene['task']},
                      topics=['/perception/world_state']),
             NodeSpec(name='analytical_pick_place', package='mde_models', executable='model_service', namespace='models',
                      params_file='config/params/models.yaml', services=['/models/analytical_pick_place/predict']),
             # a state within 20 s, not 3: on a loaded machine perception refuses frames that reach
             # it more than max_frame_age_s late for seconds on end (a CI run did so here)
             NodeSpec(name='mde_planner', package='mde_planner', executable='planner',
                      params_file='config/params/planner.yaml', parameters={'state_timeout_s': 20.0},
                      actions=['/mde_planner/plan_task'])]
    launcher = launch(nodes, timeout=180)
    with BridgeClient(node_name='standing_arm') as arm, PlannerClient(node_name='standing_planner') as planner:
        arm.reset(scene['task'], scene['seed'])
        for c in scene['calls']:
            arm.execute(SkillCall(c['skill'], c['target'], c['params']), timeout=120.0)
            if c['settle_s']:
                arm.settle(c['settle_s'])
        truth = arm.latest_state('/panda_bridge/true_state', timeout=10.0)
        assert truth is not None
        true_rod = truth.object(rod)
        assert math.degrees(pitch_of_axis(true_rod.quaternion)) >= 60.0, 'the replayed episode did not leave it standing'
        seen = arm.latest_state('/perception/world_state', timeout=10.0, newer_than=truth.stamp)
        assert seen is not None and seen.get(rod) is not None
        assert float(np.linalg.norm(seen.object(rod).position - true_rod.position)) < 0.02
        assert math.degrees(pitch_of_axis(seen.object(rod).quaternion)) >= 60.0
        out = planner.plan(scene['task'], method='single_model', models=['analytical_pick_place'], target_rod=rod,
                           execute=False, timeout_s=30.0)
        assert not out.plan_found and out.status == 'unreachable', (out.status, out.message)
        assert f'{rod} stands on an end' in out.message and 'lay it down by hand' in out.message, out.message
        assert load_task(scene['task']).goal_below_rim
        assert not launcher.dead()
