"""Two graphs on one ROS domain: a second bridge refuses to start, naming the domain, and the
first keeps serving, even while the first is busy with a skill on a loaded machine; the leftover
of a killed bridge does not stop its respawn, under the same load; of two bridges started
together, exactly one serves."""
import contextlib
import os
import signal
import subprocess
import sys
import threading
import time

import pytest

from mdecli.launcher import Launcher, NodeSpec, StackSpec

pytestmark = [pytest.mark.graph, pytest.mark.slow]

BRIDGE = NodeSpec(name='panda_bridge', package='panda_bridge', executable='bridge',
                  params_file='config/params/panda_bridge.yaml', parameters={'publish_cameras': False},
                  services=['/panda_bridge/reset_scene'], actions=['/panda_bridge/execute_skill'])
REFUSED = 'another /panda_bridge/execute_skill server is running on ROS_DOMAIN_ID={}'


@contextlib.contextmanager
def cpu_load(n: int = 2):
    """`n` busy-loop processes beside the test (a load of about n on top of what runs)."""
    procs = [subprocess.Popen([sys.executable, '-c', 'while True: pass']) for _ in range(n)]
    try:
        yield
    finally:
        for p in procs:
            p.kill()
            p.wait()


def _run_until_exit(launcher: Launcher, timeout: float = 90.0) -> tuple[int, str]:
    child = launcher.children[0]
    code = child.proc.wait(timeout=timeout)
    child.wait_output()
    return code, '\n'.join(launcher.lines)


def _launcher(name: str) -> Launcher:
    lines: list[str] = []
    launcher = Launcher(StackSpec(name, [BRIDGE], 90.0), out=lines.append)
    launcher.lines = lines
    return launcher


def test_a_second_bridge_refuses_to_start_while_the_first_is_busy_on_a_loaded_machine(launch):
    from panda_bridge.client import BridgeClient

    from mde_core import skills
    launch([BRIDGE])
    domain = os.environ['ROS_DOMAIN_ID']
    with BridgeClient(node_name='two_graphs_client') as arm:
        done = threading.Event()
        outcomes: list = []

        def keep_busy():   # the first bridge's Python steps skills all the while the second one looks
            while not done.is_set():
                state = arm.reset('rod_in_box', 4)
                outcomes.append(arm.execute(skills.pick_calls(state, 'rod_0', n=1)[0]))
        worker = threading.Thread(target=keep_busy, daemon=True)
        second = _launcher('second')
        with cpu_load(2):
            worker.start()
            try:
                second.start()   # (its readiness cannot tell: the first bridge's names are all there)
                code, out = _run_until_exit(second)
            finally:
                second.stop()
                done.set()
                worker.join(timeout=120)
        assert code == 1, out
        assert REFUSED.format(domain) in out, out
        assert 'Traceback' not in out
        # the first graph's skills were not disturbed, and its arm still answers
        assert outcomes and all(o.accepted for o in outcomes), outcomes
        state = arm.reset('rod_in_box', 4)
        assert {o.name for o in state.rods()} == {'rod_0', 'rod_1'}


def test_a_killed_bridges_leftover_does_not_stop_the_next_one_on_a_loaded_machine(launch):
    """DDS may list a SIGKILLed bridge for about 20 s: a bridge started at once (as the launcher's
    respawn does) finds its claim silent, or not at all, and starts."""
    from panda_bridge.client import BridgeClient
    first = launch([BRIDGE])
    with cpu_load(2):
        os.killpg(first.children[0].proc.pid, signal.SIGKILL)
        first.children[0].proc.wait(timeout=10)
        again = launch([BRIDGE], timeout=120.0)
        # readiness alone cannot tell (the leftover's names may be what the launcher saw): the
        # new bridge's own scene reset is logged after its check (both launchers log to one list)
        deadline = time.monotonic() + 60
        while sum('scene rod_in_box reset with seed 0' in ln for ln in again.lines) < 2 \
                and again.children[0].poll() is None and time.monotonic() < deadline:
            time.sleep(0.2)
    out = '\n'.join(again.lines)
    assert again.children[0].poll() is None, out
    assert not any('another /panda_bridge/execute_skill server is running' in ln for ln in again.lines), out
    with BridgeClient(node_name='leftover_client') as arm:
        assert arm.reset('rod_in_box', 2).rods()


def test_of_two_bridges_started_together_exactly_one_serves():
    from panda_bridge.client import BridgeClient
    a, b = _launcher('a'), _launcher('b')
    try:
        a.start()
        b.start()
        # the one that started later gives way; which one that is, the test does not know
        deadline = time.monotonic() + 90
        while a.children[0].poll() is None and b.children[0].poll() is None and time.monotonic() < deadline:
            time.sleep(0.1)
        exited = [x for x in (a, b) if x.children[0].poll() is not None]
        assert len(exited) == 1, '\n'.join(a.lines + b.lines)
        (loser,) = exited
        winner = b if loser is a else a
        code, out = _run_until_exit(loser)
        assert code == 1 and REFUSED.format(os.environ['ROS_DOMAIN_ID']) in out, out
        with BridgeClient(node_name='together_client') as arm:
            assert arm.reset('rod_in_box', 3).rods()
        assert winner.children[0].poll() is None, '\n'.join(winner.lines)
    finally:
        a.stop()
        b.stop()
