# The franky lab (franky_lab.yaml) with the rod_in_drawer scene: franky-sim compiles one scene per
# process, so each task has its own lab.
name: franky_lab_drawer
include: franky_lab.yaml
nodes:
  - name: panda_bridge
    parameters: {task: rod_in_drawer}
  - name: lab
    parameters: {task: rod_in_drawer}
