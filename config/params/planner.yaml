/**:
  ros__parameters:
    preconditions: service     # service: /mde/estimate_deviation; rule_oracle: the hand-written oracle (tests)
    model_timeout_s: 30.0      # a model or MDE call with no answer by then aborts the goal, naming the model
    state_timeout_s: 3.0       # no fresh perceived state by then (at a goal's start, after a step): abort
    skill_accept_timeout_s: 30.0  # the arm must accept (or reject) a skill goal by then
    skill_timeout_s: 120.0     # a skill the arm has not finished by then is canceled and the goal aborted
    arm_silence_s: 3.0         # no robot state from the bridge for that long during a skill: abort (bridge died)
    service_wait_s: 2.0        # how long a goal waits for a service to appear
    record_dir: runs/search    # one search record (JSON) per goal
    result_timeout_s: 60.0     # a finished goal's result is kept this long for its client (rclpy's default: 900 s)
