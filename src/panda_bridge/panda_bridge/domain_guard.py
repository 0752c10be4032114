"""One arm per ROS domain: a bridge refuses to start where another bridge already serves skills.

Two graphs on one ROS_DOMAIN_ID share every name: a second graph's resets and skills would reach
the first graph's arm, and both would report success. So at start, before it offers its own
action, the bridge looks for another server of it. A server that is listed may be alive, or the
leftover of a process that was killed: DDS keeps a killed participant's endpoints listed until
its lease runs out (20 s with Fast DDS's defaults), which is exactly when a respawned bridge
starts. A listed server is therefore asked for the result of a goal that does not exist (the
action's get_result service answers that at once, without side effects); only one that answers
counts.
"""
from __future__ import annotations

import time
import uuid

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node


def live_action_server(node: Node, action: str, action_type, *, since: float,
                       discovery_s: float = 8.0, probe_s: float = 8.0) -> bool | None:
    """True: another live server of `action` (a fully qualified name) is on this domain. False: one
    is listed but did not answer within `probe_s` (a dead process's leftover). None: none listed
    `discovery_s` after `since` (time.monotonic() when the node was created: discovery of the
    peers already there runs in the background meanwhile, while the backend is built; it took
    0.1 s on an idle machine and 1-2.2 s on a loaded one; a participant whose start-up burst of
    announcements is missed is seen at its next one, 3 s later: at 3 s a running bridge was missed
    once in CI, and at 5 s once more, with the bridge's start 1 s longer for the arm's frames)."""
    send_goal = f'{action}/_action/send_goal'
    while send_goal not in {name for name, _ in node.get_service_names_and_types()}:
        if time.monotonic() >= since + discovery_s:
            return None
        time.sleep(0.05)
    probe = rclpy.create_node(f'{node.get_name()}_domain_probe_{uuid.uuid4().hex[:8]}', context=node.context,
                              start_parameter_services=False, enable_rosout=False)
    executor = SingleThreadedExecutor(context=node.context)
    try:
        executor.add_node(probe)
        client = probe.create_client(action_type.Impl.GetResultService, f'{action}/_action/get_result')
        deadline = time.monotonic() + probe_s
        if not client.wait_for_service(timeout_sec=probe_s):
            return False
        # a request sent before the server has matched this client's reply reader can be lost:
        # ask again every half second until one is answered
        futures = []
        while time.monotonic() < deadline:
            request = action_type.Impl.GetResultService.Request()
            request.goal_id.uuid = list(uuid.uuid4().bytes)
            futures.append(client.call_async(request))
            resend = min(deadline, time.monotonic() + 0.5)
            while time.monotonic() < resend:
                executor.spin_once(timeout_sec=0.05)
                if any(f.done() for f in futures):
                    return True
        return False
    finally:
        executor.shutdown()
        probe.destroy_node()
