"""Which seeds are for what (config/seeds.yaml): the training, validation, evaluation and held-out
ranges, so that no choice is made on the evaluation's seeds. Plain Python."""
from __future__ import annotations

import functools
import importlib.resources
import re
from collections.abc import Iterable

import yaml


@functools.lru_cache(maxsize=1)
def ranges() -> dict[str, tuple[int, int]]:
    text = (importlib.resources.files('mde_core') / 'config' / 'seeds.yaml').read_text()
    return {k: (int(v[0]), int(v[1])) for k, v in yaml.safe_load(text)['ranges'].items()}


def purpose(seed: int) -> str:
    """The range a seed belongs to ('' for none)."""
    for name, (lo, hi) in ranges().items():
        if lo <= seed <= hi:
            return name
    return ''


def overlaps_evaluation(first: int, count: int) -> bool:
    lo, hi = ranges()['evaluation']
    return first <= hi and first + count - 1 >= lo


# '<task>-<how>-<seed>' (direct collections); a planner goal's id ('20261224-090126-1f6020': date,
# time, a random hex) names no seed, though its last part may be all digits
_SEED = re.compile(r'^[A-Za-z_]+-[A-Za-z_]+-(\d+)$')


def seed_ranges(episode_ids: Iterable[str]) -> dict[str, list[int]]:
    """{purpose: [lowest seed, highest seed]} of episodes named '<task>-<how>-<seed>' (as the
    collections name them); episodes without a seed in their name are left out."""
    out: dict[str, list[int]] = {}
    for e in episode_ids:
        m = _SEED.search(str(e))
        if not m:
            continue
        s = int(m.group(1))
        name = purpose(s) or 'unassigned'
        lo_hi = out.setdefault(name, [s, s])
        lo_hi[0], lo_hi[1] = min(lo_hi[0], s), max(lo_hi[1], s)
    return out
