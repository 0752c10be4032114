# The franky lab (franky_lab.yaml) with the rod_under_bar scene, the bar included: franky-sim
# compiles one scene per process, so each task has its own lab. (The bridge takes the task from
# each planning goal.)
name: franky_lab_bar
include: franky_lab.yaml
nodes:
  - name: lab
    parameters: {task: rod_under_bar}
