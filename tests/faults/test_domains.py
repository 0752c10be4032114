"""`./mde demo` runs on a ROS domain of its own unless told which, says which, and its nodes
inherit it; a domain with nodes on it is not chosen."""
import os
import pathlib
import re
import subprocess

import pytest

from mdecli import domains
from mdecli.launcher import NodeSpec

ROOT = pathlib.Path(__file__).resolve().parents[2]
STACK = 'tests/faults/stacks/says_domain.yaml'   # one node that prints its ROS_DOMAIN_ID and exits

pytestmark = pytest.mark.graph


def _demo(*args):
    r = subprocess.run([str(ROOT / 'mde'), 'demo', '--config', STACK, *args], cwd=ROOT, capture_output=True,
                       text=True, timeout=120, env=dict(os.environ))
    return r.stdout + r.stderr


def test_demo_runs_on_a_domain_of_its_own_and_says_which():
    out = _demo()
    m = re.search(r'\[demo\] on ROS_DOMAIN_ID=(\d+) \(a domain of its own', out)
    assert m, out
    domain = int(m.group(1))
    assert domain in domains.CANDIDATES and domain != int(os.environ['ROS_DOMAIN_ID'])
    assert f'started on ROS_DOMAIN_ID {domain}' in out, out   # what the demo's nodes got


def test_demo_takes_the_domain_it_is_told():
    out = _demo('--domain', '77')
    assert '[demo] on ROS_DOMAIN_ID=77 (as asked)' in out and 'started on ROS_DOMAIN_ID 77' in out, out


def test_a_domain_with_nodes_on_it_is_skipped(launch):
    busy = int(os.environ['ROS_DOMAIN_ID'])   # the test run's graph is here
    launch([NodeSpec(name='analytical_pick_place', package='mde_models', executable='model_service',
                     namespace='models', services=['/models/analytical_pick_place/predict'])])
    assert domains.domain_in_use(busy)
    chosen = domains.own_domain([busy] + domains.CANDIDATES, start=0)
    assert chosen != busy and chosen in domains.CANDIDATES
