# One node of config/stack/emulated.yaml, for its own container (docker/compose.yaml).
name: mde_planner
ready_timeout: 120
nodes:
- name: mde_planner
  package: mde_planner
  executable: planner
  params: config/params/planner.yaml
  respawn: true
  ready:
    actions:
    - /mde_planner/plan_task
