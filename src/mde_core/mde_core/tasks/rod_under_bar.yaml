# RodUnderBar: put the target rod into a long, deep box when both rods' centres lie under a bar.
# Why this task exists (issue 40; its design measured in bench/results/task_candidates_*.md, the
# candidates in bench/task_candidates/): every grasp the hand can reach is near a rod's end, where
# a steel rod pivots in the fingers and rests on the table at ~43 deg; the drop then drags it over
# the box's near rim. Analytical (Pick & Place), which holds a grasped rod rigid, predicts neither:
# every plan made from it alone loses the rod on the way. The simulator predicts both steps, with
# the finer physics below, so the multi-model planner has to use it here, and only here.
include: common.yaml  # workspace, transit height, table, rods and the shared settings
name: rod_under_bar
description: Place one of two steel rods, their centres under a bar, into a long, deep box beyond their ends.
box:
  center: [0.50, -0.28]        # its +y wall at y = 0.00, clear of a hand at a rod's -y end (y >= 0.06)
  size: [0.32, 0.56, 0.18]     # outer extents: long enough for a released pivoted rod to lie down, deep enough to hold it
  wall: 0.012
obstacles:                     # static boxes the emulated world and the simulator both build (scene_mjcf)
  # along x over y = 0.20, from x = 0.32 to 0.68: above every start rod's centre. Its underside
  # (0.13) is above a rod hanging from an end grasp; the hand cannot pass it, so the centre and
  # half-way grasps are blocked, the end grasps are clear (start.hand_footprint along a rod: 0.064)
  - {name: bar, center: [0.50, 0.20, 0.14], size: [0.36, 0.06, 0.02]}
start:                # start-state distribution of reset_scene (with common.yaml's)
  rod_x: [0.42, 0.58]          # the two rods side by side
  rod_y: [0.19, 0.21]          # centres under the bar (half width 0.03)
  rod_yaw: [-1.7208, -1.4208]  # along y (-pi/2 +- 0.15), across the bar: an end grasp at the -y end carries the rod along itself
  min_rod_gap: 0.12            # the rods' axes this far apart: a hand at one rod's end (0.104 each side) clears the other
generators:
  drop:
    offsets: [[0.0, 0.0], [-0.05, 0.0], [-0.03, 0.0], [0.03, 0.0], [0.0, 0.025], [0.0, -0.025]]   # rod centre from the box centre (m)
models: [simulator, analytical_pick_place]   # slowest to fastest: the planner's order (anchor first)
skills: [pick, lift_and_drop]
planner:             # the multi-queue planner's settings for this task (src/mde_planner; with common.yaml's)
  weights: [10.0, 1.0]         # one per model above, decreasing
  eps: 5.0                     # heuristic inflation (rod_in_box's)
model_options:       # the models' view of this task, over src/mde_models/mde_models/models/models.yaml
  # The simulator's defaults lose the pivoted rod where the rim drags it (a 5 ms step, the pyramidal
  # cone without noslip, no torsion at the pads, a carry at 3x the arm's speed). Here: the emulated
  # world's contact set, torsion at the pads and the arm's mean transit speed; about 0.3-0.6 s a
  # prediction against the defaults' 0.03-0.1 s (bench/task_candidates/rod_under_bar_y3.yaml).
  simulator:
    timestep: 0.002
    cone: elliptic
    impratio: 10
    noslip_iterations: 20
    pad_condim: 4
    ee_speed: 0.16
