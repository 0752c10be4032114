"""Leaves a node running past its last test: its domain must not be given back."""
import os
import subprocess
import sys
import time

from mdecli import domains


def test_leaves_a_node_behind():
    domain = int(os.environ['ROS_DOMAIN_ID'])
    proc = subprocess.Popen([sys.executable, '-c', 'import rclpy, time; rclpy.init(); '
                             'n = rclpy.create_node("left_behind"); time.sleep(120)'],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)   # (the run's output does not wait for it)
    deadline = time.monotonic() + 30
    while not domains.participants_on(domain) and time.monotonic() < deadline:
        time.sleep(0.05)
    print('DOMAIN', domain, 'LEFT', proc.pid)
