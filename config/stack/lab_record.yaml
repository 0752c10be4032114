# The simulated lab with the transition recorder (as hardware_record.yaml adds it to the real cell):
# every executed step into a new bag under bags/, perceived states only, as a real cell records.
name: lab_record
include: lab.yaml
nodes:
  - name: transition_recorder
    package: mde_estimators
    executable: transition_recorder
    params: config/params/mde.yaml
