# The default stack with the transition recorder: every Transition on /mde/transitions into a new
# bag under bags/ (./mde up --config config/stack/emulated_record.yaml). Everything else is
# emulated.yaml's: this file only adds the recorder.
name: emulated_record
include: emulated.yaml
nodes:
  - name: transition_recorder
    package: mde_estimators
    executable: transition_recorder
    params: config/params/mde.yaml
