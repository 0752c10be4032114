"""A ROS domain of its own for `./mde demo`.

Two graphs on one ROS_DOMAIN_ID share every name: a demo next to a running `./mde up` (or a second
demo) would send its resets and skills to the other graph's arm. The demo therefore runs on a
domain that no other participant on this machine uses, unless it is told which (`--domain N`).
Candidates are the domain ids that keep Fast DDS's ports below Linux's ephemeral range, apart
from 0 (a user's default) and 20-89 (the test suite's).
"""
from __future__ import annotations

import os
import time

CANDIDATES = list(range(90, 102)) + list(range(215, 233))


_PROBES: dict[int, tuple] = {}   # domain -> (context, node), kept for the life of the process


def _probe(domain: int):
    """One probe node per domain for the life of this process. A probe shut down and made again at
    once on the same domain did not see the nodes the first one saw within seconds (Fast DDS, seen
    in 1 of 2 tries); one that stays keeps what discovery found."""
    if domain not in _PROBES:
        import atexit

        import rclpy
        from rclpy.context import Context
        context = Context()
        rclpy.init(context=context, domain_id=domain,
                   args=['--ros-args', '--disable-rosout-logs', '--log-level', 'error'])
        node = rclpy.create_node('mde_domain_probe', context=context, enable_rosout=False,
                                 start_parameter_services=False)
        _PROBES[domain] = (context, node)
        if len(_PROBES) == 1:
            atexit.register(close_probes)
    return _PROBES[domain][1]


def close_probes() -> None:
    import rclpy
    while _PROBES:
        _, (context, node) = _PROBES.popitem()
        node.destroy_node()
        rclpy.try_shutdown(context=context)


def domain_in_use(domain: int, *, listen_s: float = 4.0) -> bool:
    """Whether any other ROS node answers discovery on `domain` within `listen_s` (localhost).
    Probe nodes (ours and other demos') do not count. Fast DDS announces a participant in a burst
    at its start and then every 3 s: a probe that misses the burst sees it only at the next
    announcement, so it listens for longer than that (1.5 s missed a running node in CI)."""
    node = _probe(domain)
    deadline = time.monotonic() + listen_s
    while True:
        if [n for n, _ in node.get_node_names_and_namespaces() if n != 'mde_domain_probe']:
            return True
        if time.monotonic() >= deadline:
            return False
        time.sleep(0.05)


def own_domain(candidates: list[int] | None = None, *, start: int | None = None) -> int:
    """The first free domain among the candidates, starting from a pid-derived one (two demos
    started together rarely probe the same id first)."""
    candidates = CANDIDATES if candidates is None else candidates
    first = (os.getpid() if start is None else start) % len(candidates)
    try:
        for domain in candidates[first:] + candidates[:first]:
            if not domain_in_use(domain):
                return domain
    finally:
        close_probes()   # no probe outlives the choice (a lingering one stayed on the chosen domain)
    raise RuntimeError(f'every ROS domain the demo may use ({candidates[0]}-{candidates[-1]}) has nodes on it; '
                       f'choose one with --domain N')


def use_demo_domain(requested: int | None, out=print) -> int:
    """Set ROS_DOMAIN_ID for the demo and the nodes it starts (before rclpy is initialised) and
    say which it is."""
    if requested is not None:
        domain, why = requested, 'as asked'
    else:
        domain, why = own_domain(), 'a domain of its own; --domain N chooses one'
    os.environ['ROS_DOMAIN_ID'] = str(domain)
    out(f'[demo] on ROS_DOMAIN_ID={domain} ({why}), discovery '
        f'{os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE", "SUBNET")}', flush=True)
    return domain
