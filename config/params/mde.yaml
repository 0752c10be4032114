# The MDE service (/mde/estimate_deviation) and the transition recorder.
mde:
  ros__parameters:
    artifacts: ''          # an artifact directory from ./mde train; empty: the shipped defaults
transition_recorder:
  ros__parameters:
    bag_dir: bags          # each start writes a new bag directory here (relative: to the working directory)
    bag_name: ''           # empty: transitions_<UTC time>
    topic: /mde/transitions
