"""A task's picture for the docs: the scene from above at a start state, then from the side after
the end-grasp pick and during the drop, rendered from the emulated world (exact images, no sensor
model). Written for rod_under_bar, whose point is what the side views show: the rod pivoted in the
fingers, resting on the table, then dragged over the box's near rim.

    eval "$(./mde env)" && python bench/task_picture.py [--task rod_under_bar] [--seed 70400] \
        [--out docs/img/rod_under_bar.png]

The drop's frame is taken when the carried rod first touches the box (a contact of the rod with a
box geom), or at the transit's middle where it never does.
"""
from __future__ import annotations

import argparse
import os
import pathlib
import sys

ROOT = pathlib.Path(__file__).resolve().parent.parent
for p in (ROOT / 'src').iterdir():
    sys.path.insert(0, str(p))
os.environ.setdefault('MUJOCO_GL', 'egl')

import matplotlib  # noqa: E402

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402
import mujoco  # noqa: E402
import numpy as np  # noqa: E402
from mde_core.skills import drop_calls, pick_calls  # noqa: E402
from panda_emulation.emulator import EmulatedWorld  # noqa: E402

SIDE = {'lookat': (0.50, -0.02, 0.12), 'distance': 0.85, 'azimuth': 180.0, 'elevation': -12.0}


def side_view(world: EmulatedWorld, size=(480, 640)) -> np.ndarray:
    """The scene seen from beside the table (+x, looking back at the robot): y runs across the image."""
    r = mujoco.Renderer(world.model, *size)
    cam = mujoco.MjvCamera()
    cam.lookat[:] = SIDE['lookat']
    cam.distance, cam.azimuth, cam.elevation = SIDE['distance'], SIDE['azimuth'], SIDE['elevation']
    r.update_scene(world.data, camera=cam)
    img = r.render().copy()
    r.close()
    return img


def touches_box(world: EmulatedWorld, rod: str) -> bool:
    m, d = world.model, world.data
    for i in range(d.ncon):
        a, b = m.geom(d.contact[i].geom1).name, m.geom(d.contact[i].geom2).name
        if rod in (a, b) and any(n.startswith('box_wall') for n in (a, b)):
            return True
    return False


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--task', default='rod_under_bar')
    ap.add_argument('--seed', type=int, default=70400)
    ap.add_argument('--out', default=str(ROOT / 'docs/img/rod_under_bar.png'))
    args = ap.parse_args()
    world = EmulatedWorld(sensor_model='none')
    s0 = world.reset(args.task, args.seed)
    rod = f'rod_{args.seed % 2}'
    _, frames = world.capture(['overhead_camera'])
    overhead = frames['overhead_camera'][0]
    pick = pick_calls(s0, rod, task=world.task, keep_blocked=True)[1]   # the end grasp nearest the box
    r = world.execute(pick)
    after_pick = side_view(world)
    drop = drop_calls(r.final_state, world.task)[0]
    shots: list[tuple[bool, np.ndarray]] = []   # (the rod touches the box, the view), through the transit

    def feedback(phase: str, _progress: float) -> None:
        if phase == 'transit' and not any(t for t, _ in shots):
            shots.append((touches_box(world, rod), side_view(world)))
    r2 = world.execute(drop, feedback=feedback)
    touching = [img for t, img in shots if t]
    shot = touching[:1] or [img for _, img in shots[len(shots) // 2:len(shots) // 2 + 1]]
    final = world.settle(1.0)
    at_rest = side_view(world)
    goal = world.task.goal_problem(final, rod) or 'in the box'
    panels = [(overhead, f'{args.task}, seed {args.seed}: from above (the bar over both rods)'),
              (after_pick, f'{pick.skill} at the end of {rod}: it pivots and rests on the table'),
              (shot[0] if shot else at_rest, 'the drop: the rod meets the near rim' if touching else 'the drop, in transit'),
              (at_rest, f'at rest: {goal} ({"done" if r2.success else r2.message})')]
    fig, axes = plt.subplots(1, 4, figsize=(16, 3.6))
    for ax, (img, title) in zip(axes, panels):
        ax.imshow(img)
        ax.set_title(title, fontsize=8)
        ax.axis('off')
    fig.tight_layout()
    out = pathlib.Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=90)
    print(f'wrote {out} ({out.stat().st_size // 1024} kB); the rod at rest: {goal}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
