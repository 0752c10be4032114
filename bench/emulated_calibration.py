"""The emulated cell's design calibration, written as a calibration file
(mde_perception.calibration): the overhead camera's extrinsics and the hand camera's hand-eye
transform where the MJCF puts them, read from the emulator's geometry with the exact cameras
(`sensor_model: none`, no mounting error). What a lab believes before it calibrates: the start
of `./mde calibrate`, which estimates where the cell's cameras truly sit (config/calibration/emulated.yaml).

    python bench/emulated_calibration.py [--out config/calibration/nominal.yaml]

Also checks the hand-eye transform at a second arm pose (after a pick): the camera pose composed
from the robot state and the mount must be where the emulator renders from.
"""
from __future__ import annotations

import argparse
import pathlib
import sys

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parent.parent


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--out', default=str(ROOT / 'config' / 'calibration' / 'nominal.yaml'))
    args = ap.parse_args()
    from mde_perception.calibration import Calibration, mount_from_world
    from panda_emulation.emulator import EmulatedWorld

    from mde_core import skills
    world = EmulatedWorld('rod_in_box', camera_width=64, camera_height=48, sensor_model='none')
    try:
        state = world.reset('rod_in_box', 0)
        over, hand = world.camera_model('overhead_camera'), world.camera_model('hand_camera')
        calib = Calibration({
            'overhead_camera': mount_from_world('world', over.position, over.rotation),
            'hand_camera': mount_from_world('grasp', hand.position, hand.rotation, state.ee_position, state.ee_quaternion),
        })
        pick = next(c for c in skills.generate_calls(state, world.task) if c.skill == 'pick')
        after = world.execute(pick).final_state
        moved = world.camera_model('hand_camera')
        pos, rot = calib.mount('hand_camera').pose(after.ee_position, after.ee_quaternion)
        err_p, err_r = float(np.linalg.norm(pos - moved.position)), float(np.abs(rot - moved.rotation).max())
        print(f'hand-eye check after a pick: position {err_p * 1e3:.3f} mm, rotation {err_r:.2e}')
        if err_p > 1e-4 or err_r > 1e-4:
            print('the hand camera does not follow the grasp frame rigidly', file=sys.stderr)
            return 1
    finally:
        world.close_renderers()
    out = calib.save(args.out, header='The emulated cell\'s design calibration: the cameras where the MJCF puts them, before any\n'
                     'mounting error (bench/emulated_calibration.py; `./mde calibrate` starts from it). The overhead\n'
                     'camera in world, the hand camera in the grasp frame. Regenerate with the script.')
    print(f'wrote {out}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
