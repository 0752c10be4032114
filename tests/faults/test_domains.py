"""`./mde demo` runs on a ROS domain of its own unless told which, says which, and its nodes
inherit it; a domain with nodes on it is not chosen."""
import contextlib
import os
import pathlib
import re
import signal
import subprocess
import sys
import time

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
    mine = os.environ['ROS_DOMAIN_ID']   # this module's own: no other graph is on it
    out = _demo('--domain', mine)
    assert f'[demo] on ROS_DOMAIN_ID={mine} (as asked)' in out and f'started on ROS_DOMAIN_ID {mine}' in out, out


def test_a_domain_with_nodes_on_it_is_skipped(launch):
    busy = int(os.environ['ROS_DOMAIN_ID'])   # the test run's graph is here
    launch([NodeSpec(name='analytical_pick_place', package='mde_models', executable='model_service',
                     namespace='models', services=['/models/analytical_pick_place/predict'])])
    assert domains.domain_in_use(busy)
    chosen = domains.own_domain([busy] + domains.CANDIDATES, start=0)
    assert chosen != busy and chosen in domains.CANDIDATES


# --- claims: what the demo, the benchmarks and every test module stand on -----------------------
PARTICIPANT = 'import rclpy, sys, time; rclpy.init(domain_id=int(sys.argv[1])); n = rclpy.create_node("held"); time.sleep(300)'
TRY_CLAIM = ('import sys; from mdecli import domains; c = domains.try_claim(int(sys.argv[1])); '
             'print("claimed" if c else "refused", flush=True); sys.stdin.read()')


# Domains no one else in this suite claims (outside both the demos' and the test modules' ranges): a
# test that releases one and expects to claim it again must not find another worker has taken it
UNCONTESTED = [d for d in range(150, 200) if d not in domains.CANDIDATES and d not in domains.TEST_CANDIDATES]


def _wait(predicate, timeout=30.0):
    deadline = time.monotonic() + timeout
    while not predicate():
        assert time.monotonic() < deadline, 'timed out'
        time.sleep(0.05)


def _other_process_claims(domain: int) -> str:
    proc = subprocess.run([sys.executable, '-c', TRY_CLAIM, str(domain)], cwd=ROOT, input='', capture_output=True,
                          text=True, timeout=60)
    return proc.stdout.strip() or proc.stderr


def test_a_claimed_domain_or_one_with_a_participant_on_it_is_not_claimed_again():
    claim = domains.claim_free_domain(UNCONTESTED)
    d = claim.domain
    try:
        assert _other_process_claims(d) == 'refused'          # held by this process's lock
        node = subprocess.Popen([sys.executable, '-c', PARTICIPANT, str(d)], cwd=ROOT)
        try:
            _wait(lambda: domains.participants_on(d))           # its ports, read from the kernel
            assert any(f'{node.pid} (' in h for h in domains.holders(d)), domains.holders(d)
            claim.release()
            assert _other_process_claims(d) == 'refused'      # not locked, but a participant is on it
        finally:
            node.kill()
            node.wait()
        assert domains.wait_until_empty(d, timeout=10) == []   # gone with the process
        assert _other_process_claims(d) == 'claimed'
    finally:
        claim.release()


def test_a_killed_claimants_domain_is_free_again():
    d = domains.claim_free_domain(UNCONTESTED)
    d.release()
    holder = subprocess.Popen([sys.executable, '-c', TRY_CLAIM, str(d.domain)], cwd=ROOT, stdin=subprocess.PIPE,
                              stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == 'claimed'
        assert _other_process_claims(d.domain) == 'refused'
    finally:
        holder.kill()
        holder.wait()
    assert _other_process_claims(d.domain) == 'claimed'      # the lock went with the process


SUITE = ROOT / 'tests' / 'faults' / 'domain_suite'


def _inner_pytest(*modules, env=None):
    return subprocess.run([sys.executable, '-m', 'pytest', '-p', 'no:cacheprovider', '-n', '0', '-s', '-q',
                           '-o', 'python_files=mod_*.py', *[str(SUITE / m) for m in modules]],
                          cwd=ROOT, capture_output=True, text=True, timeout=240, env=dict(os.environ, **(env or {})))


def test_each_module_of_a_run_gets_a_domain_of_its_own_that_nothing_else_is_on():
    """Modules a and b of an inner run start their search where this test holds one domain and a
    process of another run sits on the next: they skip both, and take one each."""
    held = domains.claim_free_domain(domains.TEST_CANDIDATES)
    i = domains.TEST_CANDIDATES.index(held.domain)
    other = domains.TEST_CANDIDATES[(i + 1) % len(domains.TEST_CANDIDATES)]
    node = subprocess.Popen([sys.executable, '-c', PARTICIPANT, str(other)], cwd=ROOT)
    try:
        _wait(lambda: domains.participants_on(other))
        r = _inner_pytest('mod_a.py', 'mod_b.py', env={'MDE_TEST_DOMAIN_START': str(i)})
    finally:
        node.kill()
        node.wait()
        held.release()
    assert r.returncode == 0, r.stdout + r.stderr
    got = [int(x) for x in re.findall(r'DOMAIN (\d+)$', r.stdout, re.M)]
    assert len(got) == 2 and got[0] != got[1], r.stdout
    assert not {held.domain, other} & set(got), (held.domain, other, got)


def test_a_module_whose_node_outlives_it_fails_naming_the_process():
    r = _inner_pytest('mod_leaks.py', env={'MDE_TEST_EMPTY_TIMEOUT_S': '2'})
    m = re.search(r'DOMAIN (\d+) LEFT (\d+)', r.stdout)
    assert m, r.stdout + r.stderr
    domain, pid = int(m.group(1)), int(m.group(2))
    try:
        assert r.returncode != 0, r.stdout
        assert f'participants still on ROS_DOMAIN_ID={domain}' in r.stdout and f'{pid} (' in r.stdout, r.stdout
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.kill(pid, signal.SIGKILL)
