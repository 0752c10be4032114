"""A command that brought a graph up and is then sent SIGTERM (a `kill`, a CI timeout) stops the
graph's nodes on its way out: they run in sessions of their own and would otherwise outlive it."""
import os
import pathlib
import signal
import subprocess
import sys
import time

import pytest

pytestmark = [pytest.mark.graph, pytest.mark.slow]

ROOT = pathlib.Path(__file__).resolve().parents[2]


def nodes_on(domain: int) -> list[int]:
    """Pids of this workspace's node processes on a ROS domain."""
    out = []
    for d in pathlib.Path('/proc').iterdir():
        if not d.name.isdigit():
            continue
        try:
            cmd = (d / 'cmdline').read_bytes()
            env = (d / 'environ').read_bytes().split(b'\0')
        except OSError:
            continue
        if b'ros_ws/install' in cmd and f'ROS_DOMAIN_ID={domain}'.encode() in env:
            out.append(int(d.name))
    return out


def test_sigterm_to_eval_stops_the_nodes_it_started(ros_domain, tmp_path):
    proc = subprocess.Popen([sys.executable, '-m', 'mdecli', 'eval', '--tasks', 'rod_in_box', '--methods', 'random',
                             '--seeds', '1', '--no-execute', '--domain', str(ros_domain), '--out', str(tmp_path / 'ev')],
                            cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 120
        while len(nodes_on(ros_domain)) < 3:
            assert proc.poll() is None, f'eval ended before its graph was up: {proc.stderr.read()[-2000:]}'
            assert time.monotonic() < deadline, 'the graph did not come up within 120 s'
            time.sleep(0.2)
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=60) != 0
        deadline = time.monotonic() + 30
        while nodes_on(ros_domain) and time.monotonic() < deadline:
            time.sleep(0.2)
        assert not nodes_on(ros_domain), f'nodes outlived the SIGTERM of their eval: {nodes_on(ros_domain)}'
    finally:
        if proc.poll() is None:
            proc.kill()
        for pid in nodes_on(ros_domain):
            os.kill(pid, signal.SIGKILL)
