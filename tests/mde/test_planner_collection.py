"""`./mde collect` through the planner on a graph of its own, with a collection's frames: none for
a reset nor while a skill runs and one every 5 s between, so each goal's first state comes from
the frame its task's announcement brings (`/mde_planner/task`). Were that frame missing, every
goal would wait past its state timeout (3 s) and find no plan."""
from __future__ import annotations

import os
import pathlib
import re
import subprocess

import pytest

# alone: the planner's 3 s state timeout is the point, and a loaded machine's perception can exceed it
pytestmark = [pytest.mark.graph, pytest.mark.slow, pytest.mark.alone]

ROOT = pathlib.Path(__file__).resolve().parents[2]


def test_a_planner_collection_finds_every_goals_start_state_with_frames_on_events_only(ros_domain, tmp_path):
    out = tmp_path / 'bag'
    r = subprocess.run([str(ROOT / 'mde'), 'collect', '--task', 'rod_in_box', '--episodes', '3', '--seed', '600',
                        '--methods', 'single_model:analytical_pick_place', '--out', str(out)],
                       cwd=ROOT, capture_output=True, text=True, timeout=600, env=dict(os.environ))
    assert r.returncode == 0, r.stdout + r.stderr
    found = re.search(r'single_model:analytical_pick_place: (\d+)/(\d+) plans found', r.stdout)
    assert found and found.group(1) == found.group(2) == '3', r.stdout + r.stderr
    from mde_estimators.bags import read_transitions
    transitions = read_transitions([out])
    assert len(transitions) >= 3 and {t.transition.skill.skill for t in transitions} >= {'pick'}
