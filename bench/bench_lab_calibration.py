"""`./mde calibrate --cell` on the simulated labs, measured: each lab's stack (the lab and the
bridge, as test_lab_calibration.py starts them), its `calibration` reset, then --cell through the
topics; the estimate's error against the lab's /lab/true_camera_poses (which --cell records in the
file's `calibration:` entry, never uses), the residuals and the wall time.

    python bench/bench_lab_calibration.py [--labs lab_exact lab franky_lab] [--poses 12] [--out bench/results/lab_calibration.md]

Labs: `lab_exact` (config/stack/lab_exact.yaml: exact cameras at their design poses), `lab`
(lab.yaml: the D435 model's noise and the cell seed's mounting error), `franky_lab`
(franky_lab.yaml, its world at the stack file's half speed, exact cameras) and `franky_lab_d435`
(the same with the D435 model).
"""
from __future__ import annotations

import argparse
import json
import os
import pathlib
import subprocess
import sys
import tempfile
import time

import yaml

ROOT = pathlib.Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from mdecli.domains import own_domain  # noqa: E402

LABS = {'lab_exact': ('lab_exact.yaml', {}), 'lab': ('lab.yaml', {}),
        'franky_lab': ('franky_lab.yaml', {'sensor_model': 'none'}), 'franky_lab_d435': ('franky_lab.yaml', {})}
NEEDED = ('lab', 'panda_bridge', 'frankapy_adapter')


def measure(name: str, poses: int, speed: float) -> dict:
    from panda_bridge.client import BridgeClient

    from mdecli.launcher import Launcher, StackSpec, load_stack
    stack_file, lab_parameters = LABS[name]
    full = load_stack(ROOT / 'config' / 'stack' / stack_file)
    stack = load_stack(ROOT / 'config' / 'stack' / stack_file, only=[n.name for n in full.nodes if n.name in NEEDED])
    for n in stack.nodes:
        if n.name == 'lab':
            n.parameters.update(lab_parameters)
    out = pathlib.Path(tempfile.mkdtemp()) / 'cell.yaml'
    with Launcher(StackSpec(name, stack.nodes, 180.0), out=lambda line: None) as launcher:
        launcher.wait_ready(180.0)
        with BridgeClient(namespace='/lab', node_name='bench_table') as table:
            table.latest_state('/panda_bridge/robot_state', timeout=60.0)
            table.reset('calibration', 0)
            t0 = time.monotonic()
            command = [sys.executable, '-m', 'mdecli', 'calibrate', '--cell', '--out', str(out), '--poses', str(poses),
                       '--timeout', '60', '--speed', str(speed)]
            run = subprocess.run(command, cwd=ROOT, capture_output=True, text=True, timeout=900, stdin=subprocess.DEVNULL)
            seconds = time.monotonic() - t0
    row: dict = {'lab': name, 'stack': stack_file, 'poses': poses, 'speed': speed, 'rc': run.returncode,
                 's': round(seconds, 1)}
    if run.returncode != 0 or not out.exists():
        said = [ln for ln in run.stderr.strip().splitlines() if ln.startswith('mde calibrate:')]
        row['error'] = ' '.join((said[-1] if said else run.stderr.strip() or '(no message)').split())[:600]
        return row
    meta = yaml.safe_load(out.read_text())['calibration']
    row.update({'true_pose_error': meta['true_pose_error'], 'residuals_px': meta['residuals_px'], 'methods': meta['methods'],
                'poses_used': meta['poses']})
    return row


def markdown(rows: list[dict], command: str) -> str:
    lines = ['# `./mde calibrate --cell` on the simulated labs', '',
             f'`{command}` ({time.strftime("%Y-%m-%d")}). The estimate against each lab\'s true camera poses',
             '(/lab/true_camera_poses); the bounds asked: 1 mm / 0.1 deg with exact cameras, 2 mm / 0.2 deg with the',
             'D435 model. rms: the corners\' reprojection error under the estimate.', '',
             '| lab | camera | error mm | error deg | rms px | images | wall s |', '|---|---|---|---|---|---|---|']
    for r in rows:
        if 'error' in r:
            lines.append(f'| {r["lab"]} | (failed, exit {r["rc"]}) | | | | | {r["s"]} |')
            continue
        for cam, e in r['true_pose_error'].items():
            res = r['residuals_px'][cam]
            lines.append(f'| {r["lab"]} | {cam} | {e["mm"]:.3f} | {e["deg"]:.4f} | {res["rms"]:.3f} | {res["images"]} | {r["s"]} |')
    failed = [r for r in rows if 'error' in r]
    if failed:
        lines += ['', 'Failed runs, with what --cell said:', '']
        lines += [f'- {r["lab"]}: {r["error"]}' for r in failed]
    return '\n'.join(lines)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--labs', nargs='+', default=['lab_exact', 'lab', 'franky_lab'], choices=sorted(LABS))
    ap.add_argument('--poses', type=int, default=12)
    ap.add_argument('--speed', type=float, default=0.0, help="--cell's --speed (0: the bridge's own)")
    ap.add_argument('--out', default=str(ROOT / 'bench' / 'results' / 'lab_calibration.md'))
    args = ap.parse_args()
    os.environ['ROS_DOMAIN_ID'] = str(own_domain())
    rows = []
    for name in args.labs:
        row = measure(name, args.poses, args.speed)
        rows.append(row)
        print(json.dumps(row))
        sys.stdout.flush()
    command = 'python bench/bench_lab_calibration.py ' + ' '.join(sys.argv[1:])
    out = pathlib.Path(args.out)
    out.write_text(markdown(rows, command.strip()) + '\n')
    out.with_suffix('.json').write_text(json.dumps(rows, indent=1) + '\n')
    print(f'wrote {out}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
