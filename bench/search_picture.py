"""The search of one rod_in_drawer goal as the graph draws it, beside the overhead camera's view of
the same start state (the README shows both).

Starts the emulated arm, perception, the three model services, the planner and the viz node (each
its own process), resets the scene to rod_in_drawer with a seed, keeps the first overhead frame
taken after the reset, sends a multi_queue goal (planning only) through /mde_planner/plan_task,
and waits for the viz node's PNG beside the goal's search record. The planner's preconditions come
from its rule oracle: the MDE service (/mde/estimate_deviation) is not in the graph yet.
Writes bench/results/search_rod_in_drawer.png, search_rod_in_drawer_overhead.png and
search_rod_in_drawer.json (the record).

    eval "$(./mde env)" && python bench/search_picture.py [--seed N]
"""
from __future__ import annotations

import argparse
import os
import pathlib
import shutil
import sys
import tempfile
import threading
import time

ROOT = pathlib.Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
os.environ.setdefault('ROS_DOMAIN_ID', str(60 + os.getpid() % 30))
os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')

import numpy as np  # noqa: E402

from mdecli.launcher import Launcher, NodeSpec, StackSpec  # noqa: E402

OUT = ROOT / 'bench' / 'results'
TASK = 'rod_in_drawer'


def graph(records: pathlib.Path) -> list[NodeSpec]:
    models = [NodeSpec(name=m, package='mde_models', executable='model_service', namespace='models',
                       params_file='config/params/models.yaml', services=[f'/models/{m}/predict'])
              for m in ('analytical_pick_place', 'analytical_drawer', 'simulator')]
    return [
        NodeSpec(name='panda_bridge', package='panda_bridge', executable='bridge',
                 params_file='config/params/panda_bridge.yaml', parameters={'task': TASK},
                 services=['/panda_bridge/reset_scene'], actions=['/panda_bridge/execute_skill']),
        NodeSpec(name='perception', package='mde_perception', executable='perception',
                 params_file='config/params/perception.yaml', parameters={'task': TASK},
                 topics=['/perception/world_state']),
        *models,
        NodeSpec(name='mde_planner', package='mde_planner', executable='planner',
                 params_file='config/params/planner.yaml',
                 parameters={'preconditions': 'rule_oracle', 'record_dir': str(records)},
                 actions=['/mde_planner/plan_task']),
        NodeSpec(name='viz', package='mde_viz', executable='viz', params_file='config/params/viz.yaml',
                 parameters={'picture_dir': str(records)}, topics=['/mde/scene']),
    ]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--seed', type=int, default=3)
    args = ap.parse_args()
    from mde_planner.client import PlannerClient
    from mde_viz.search_png import picture_path
    from panda_bridge.client import BridgeClient
    from sensor_msgs.msg import Image
    records = pathlib.Path(tempfile.mkdtemp(prefix='mde_search_'))
    with Launcher(StackSpec('search_picture', graph(records), 180.0), out=lambda line: None) as launcher:
        launcher.wait_ready(180.0)
        with BridgeClient(node_name='search_picture_arm') as arm, PlannerClient(node_name='search_picture') as planner:
            frames: list = []
            got = threading.Event()
            after = [float('inf')]

            def keep(m: Image) -> None:
                if m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec >= after[0] and not got.is_set():
                    frames.append(m)
                    got.set()
            arm.node.create_subscription(Image, '/overhead_camera/image_raw', keep, 5)
            after[0] = arm.now()
            arm.reset(TASK, args.seed)
            if not got.wait(30.0):
                print('no overhead frame after the reset', file=sys.stderr)
                return 1
            time.sleep(1.0)   # perception's state of the reset scene
            outcome = planner.plan(TASK, method='multi_queue', seed=args.seed, execute=False)
            print(f'{outcome.status}: {outcome.message}')
            for i, (call, model) in enumerate(zip(outcome.plan, outcome.plan_models), 1):
                print(f'  {i}. {call} <- {model}')
            record = pathlib.Path(outcome.search_record)
            png = picture_path(record)
            deadline = time.monotonic() + 60.0
            while not png.is_file() and time.monotonic() < deadline:
                time.sleep(0.2)
            if not png.is_file():
                print(f'the viz node wrote no {png}', file=sys.stderr)
                return 1
    OUT.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(png, OUT / f'search_{TASK}.png')
    shutil.copyfile(record, OUT / f'search_{TASK}.json')
    m = frames[0]
    rgb = np.frombuffer(bytes(m.data), dtype=np.uint8).reshape(m.height, m.width, 3)
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    plt.imsave(OUT / f'search_{TASK}_overhead.png', rgb)
    shutil.rmtree(records, ignore_errors=True)
    print(f'wrote {OUT / f"search_{TASK}.png"}, {OUT / f"search_{TASK}_overhead.png"} and the record')
    return 0


if __name__ == '__main__':
    sys.exit(main())
