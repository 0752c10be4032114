# The hardware stack with the transition recorder: every executed step into a new bag under bags/,
# the data `./mde train` learns the MDEs from.
name: hardware_record
include: hardware.yaml
nodes:
  - name: transition_recorder
    package: mde_estimators
    executable: transition_recorder
    params: config/params/mde.yaml
