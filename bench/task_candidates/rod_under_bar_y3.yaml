# rod_under_bar_y2 (bench/task_candidates/rod_under_bar_y2.yaml) with the simulator's view of the
# task made as fine as its carry needs (model_options: this task only; the other tasks' simulator
# is unchanged).
# Why (seeds 70100-70107 of the iteration range, probes of single steps, 2026-12-24):
# - in y2 the rod, resting on the table at ~43 deg after the end grasp, is dragged over the box's
#   near rim during the drop's diagonal climb to its pose: the emulated arm keeps it (y2's ceiling
#   24/24 on 70200-70223), the simulator's defaults lost it there in every state (their drop d
#   0.22-0.27): a coarse 5 ms step, the pyramidal cone without noslip (the grip creeps under the
#   rim's pull), no torsional friction at the pads (the rod swings freely) and a carry at 3x the
#   arm's speed;
# - with the emulated world's own contact set (a 2 ms step, the elliptic cone, impratio 10, noslip
#   20), torsion at the pads (condim 4: the emulated world's 6 less rolling friction) and the arm's
#   mean transit speed (0.16 m/s; its peak is 0.30) the simulator predicted the end-grasp pick
#   within d 0.001-0.014 and the drop within 0.006-0.05 in 7 of 8 states (one 0.106), at about
#   0.64 s a prediction against 0.03-0.1 s for the defaults. A 3 ms step or 0.25 m/s did about as
#   well (7/8, 8/8; 0.37 s), the full emulated set (pads condim 6) about as well at 2.4 s;
# - tried and left: the transit at 0.45, so that the rod hangs clear of the rim (68-75 deg) instead
#   of being dragged over it. The simulator then predicted both steps closely, but a plan from the
#   analytical model alone reached the goal too (7/7 on 70100-70106): the hanging rod is lowered
#   into the box whatever drop pose a rigid-grasp model chooses, so the task no longer needs the
#   simulator.
# A design candidate (bench/bench_task_candidates.py), not a task of the stack.
include: rod_under_bar_y2.yaml
name: rod_under_bar_y3
description: Place one of two steel rods, their centres under a bar, into a long, deep box beyond their ends.
model_options:                 # over src/mde_models/mde_models/models/models.yaml, for this task only
  simulator:
    timestep: 0.002
    cone: elliptic
    impratio: 10
    noslip_iterations: 20
    pad_condim: 4
    ee_speed: 0.16
