"""Several arms on one ROS domain (`./mde up --arms N`, on this host or others): finding them, and
handing a collection's episodes out over them.

An arm is the part of the graph that acts in one cell: its bridge, perception and planner, under
the namespace `/arm_K` (the default graph's single arm: the root namespace, named ''). The model
and MDE services are stateless and shared by all arms.

`spread_episodes` is plain Python: one thread per arm takes the next episode from a shared queue,
so a fast arm does more of them; an arm whose episode fails with `ArmLost` (its planner or
bridge gone) gives the episode back to the others and takes no more. Episodes are numbered, so
the seeds of a collection are the same whichever arm runs them.
"""
from __future__ import annotations

import queue
import re
import threading
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field

ARM = re.compile(r'^/(arm_[0-9]+)/mde_planner/plan_task/_action/send_goal$')
ROOT_PLANNER = '/mde_planner/plan_task/_action/send_goal'


def namespace(arm: str) -> str:
    """The namespace of an arm's names: '' for the root namespace's arm, '/arm_K' otherwise."""
    return f'/{arm}' if arm else ''


def arms_in(service_names: Iterable[str]) -> list[str]:
    """The arms whose planners a graph lists (from its service names): 'arm_K' for each namespaced
    one, in number order, and '' first where the root namespace has one."""
    names = set(service_names)
    found = sorted((m[1] for n in names if (m := ARM.match(n))), key=lambda a: int(a.split('_')[1]))
    return ([''] if ROOT_PLANNER in names else []) + found


class ArmLost(RuntimeError):
    """An arm stopped answering during an episode: the episode goes to another arm."""


@dataclass
class Spread:
    done: dict[str, list[int]] = field(default_factory=dict)     # per arm: the episodes it finished
    lost: dict[str, str] = field(default_factory=dict)           # arm -> why it was given up
    left: list[int] = field(default_factory=list)                # episodes no arm finished
    errors: list[str] = field(default_factory=list)              # other failures, one line each


def spread_episodes(arms: Sequence[str], episodes: Sequence[int], run: Callable[[str, int], None], *,
                    on_done: Callable[[str, int], None] = lambda arm, ep: None,
                    stop: threading.Event | None = None) -> Spread:
    """Run `run(arm, episode)` for every episode, over all arms at once (one thread each). An
    `ArmLost` puts the episode back for the other arms and ends that arm's thread; any other
    exception ends that arm's thread too (the episode is given back) and is reported in `errors`.
    Returns when every episode is done or no arm is left."""
    todo: queue.Queue[int] = queue.Queue()
    for ep in episodes:
        todo.put(ep)
    out = Spread(done={a: [] for a in arms})
    lock = threading.Lock()
    stop = stop or threading.Event()

    running = {'n': 0}    # episodes under way: one may yet come back from an arm that is lost

    def worker(arm: str) -> None:
        while not stop.is_set():
            with lock:
                try:
                    ep = todo.get_nowait()
                except queue.Empty:
                    if running['n'] == 0:
                        return
                    ep = None
                else:
                    running['n'] += 1
            if ep is None:
                stop.wait(0.1)
                continue
            try:
                run(arm, ep)
            except Exception as exc:   # ArmLost, or a failure reported in `errors`: the other arms go on
                with lock:
                    todo.put(ep)
                    running['n'] -= 1
                    out.lost[arm] = str(exc) if isinstance(exc, ArmLost) else f'{type(exc).__name__}: {exc}'
                    if not isinstance(exc, ArmLost):
                        out.errors.append(f'{arm or "/"}: episode {ep}: {type(exc).__name__}: {exc}')
                return
            with lock:
                out.done[arm].append(ep)
                running['n'] -= 1
            on_done(arm, ep)

    threads = [threading.Thread(target=worker, args=(a,), daemon=True, name=f'arm-{a or "root"}') for a in arms]
    for t in threads:
        t.start()
    for t in threads:
        while t.is_alive():
            t.join(0.2)
    while True:
        try:
            out.left.append(todo.get_nowait())
        except queue.Empty:
            break
    out.left.sort()
    return out


__all__ = ['ArmLost', 'Spread', 'arms_in', 'namespace', 'spread_episodes']
