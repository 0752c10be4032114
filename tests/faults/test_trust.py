"""Trust at the network edge: `./mde up` keeps the graph on this host unless told otherwise, on
the ROS domain of the environment."""
import os
import pathlib
import re
import signal
import subprocess
import time

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]
STACK = 'tests/faults/stacks/model_service.yaml'
SERVICE = '/models/analytical_pick_place/predict'

pytestmark = pytest.mark.graph


def _udp_ports(pid: int) -> set[int]:
    """Local ports of the UDP sockets that process `pid` holds."""
    inodes = set()
    for fd in os.listdir(f'/proc/{pid}/fd'):
        try:
            m = re.fullmatch(r'socket:\[(\d+)\]', os.readlink(f'/proc/{pid}/fd/{fd}'))
        except OSError:
            continue
        if m:
            inodes.add(m.group(1))
    ports = set()
    for table in ('udp', 'udp6'):
        for line in pathlib.Path(f'/proc/{pid}/net/{table}').read_text().splitlines()[1:]:
            fields = line.split()
            if fields[9] in inodes:
                ports.add(int(fields[1].split(':')[1], 16))
    return ports


class Up:
    """`./mde up` in the background, with the given discovery range (None: unset)."""

    def __init__(self, discovery_range):
        env = {k: v for k, v in os.environ.items() if k != 'ROS_AUTOMATIC_DISCOVERY_RANGE'}
        if discovery_range:
            env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = discovery_range
        self.proc = subprocess.Popen([str(ROOT / 'mde'), 'up', '--config', STACK], cwd=ROOT, env=env,
                                     stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        self.lines = []
        deadline = time.monotonic() + 90
        for line in self.proc.stdout:
            self.lines.append(line.rstrip())
            if 'up; Ctrl-C' in line or time.monotonic() > deadline:
                break
        started = [re.search(r'started \S+ \(pid (\d+)\)', ln) for ln in self.lines]
        self.node_pid = int(next(m for m in started if m).group(1))

    def stop(self):
        self.proc.send_signal(signal.SIGINT)
        self.proc.wait(timeout=30)


@pytest.fixture
def up_default():
    up = Up(None)
    yield up
    up.stop()


def test_the_graph_is_localhost_only_by_default_on_the_domain_of_the_environment(up_default, ros_node):
    from mde_interfaces.srv import PredictTransitions
    domain = int(os.environ['ROS_DOMAIN_ID'])
    out = '\n'.join(up_default.lines)
    assert f'ROS_DOMAIN_ID={domain}, discovery LOCALHOST' in out, out
    env = dict(kv.split('=', 1) for kv in pathlib.Path(f'/proc/{up_default.node_pid}/environ').read_text().split('\0') if '=' in kv)
    assert env['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST' and env['ROS_DOMAIN_ID'] == str(domain)
    # reachable from this host on that domain...
    assert ros_node.create_client(PredictTransitions, SERVICE).wait_for_service(timeout_sec=20.0)
    # ...and not listening for multicast discovery (RTPS: port 7400 + 250 * domain), which is how
    # participants on other hosts would find it
    assert 7400 + 250 * domain not in _udp_ports(up_default.node_pid)


def test_subnet_discovery_listens_on_the_network_when_asked():
    """The contrast to the default: with ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET the node does
    listen for multicast discovery."""
    domain = int(os.environ['ROS_DOMAIN_ID'])
    up = Up('SUBNET')
    try:
        assert f'ROS_DOMAIN_ID={domain}, discovery SUBNET' in '\n'.join(up.lines)
        deadline = time.monotonic() + 10
        while 7400 + 250 * domain not in _udp_ports(up.node_pid) and time.monotonic() < deadline:
            time.sleep(0.2)
        assert 7400 + 250 * domain in _udp_ports(up.node_pid)
    finally:
        up.stop()
