# Which seeds are for what: the one place that says it (mde_core.seeds reads it). A scene seed
# draws a start state (Task.start_state, reset_scene); a collection's episodes use consecutive
# seeds from its --seed. Training and validation data and every choice made on them (early
# stopping, which data, sizes, margins, which artifacts ship) come from their ranges only; the
# evaluation's seeds are for the final figures (./mde eval) and nothing else; benchmarks that
# measure without choosing use the held-out ranges. `./mde collect` refuses a collection that
# reaches into the evaluation's range, and `./mde train` records the seed ranges of its bags in
# the artifacts' metadata.
ranges:                 # [first, last], inclusive
  training:   [0, 9999]
  evaluation: [10000, 10999]      # ./mde eval --seed-base 10000 --seeds N (N <= 1000)
  validation: [30000, 39999]      # data to choose on (hyperparameters, margins, ensembles)
  refinement: [40000, 49999]      # new data for ./mde train --init (closed-loop, disturbed worlds)
  held_out:   [20000, 29999]      # benchmarks: planner timing (bench_expansion), MDE refinement tests
  held_out_perception: [200000, 399999]   # perception benchmarks (bench_perception, bench_sensor_model)
  perception_development: [400000, 409999]   # scenes perception's tests and tuning use (bench/standing_scenes.py)
  held_out_refinement: [50000, 59999]     # the bags refined MDEs are scored on
  calibration: [60000, 69999]     # the preconditions' risk calibration (./mde conformal), its own split
  task_design: [70000, 79999]     # designing new tasks: candidate scenes measured before one is built (bench/bench_task_candidates.py)
