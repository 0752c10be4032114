# The emulated stack with the MDE service serving preconditions calibrated for a 1 % false-hold risk
# (95 % confidence) instead of the shipped thresholds. Make the artifact first:
#   ./mde conformal --calibration-bags data/bags/box_cal data/bags/drawer_cal \
#     --test-bags data/bags/box_test data/bags/drawer_test --out runs/mde_risk1
# then: ./mde eval --config bench/stacks/emulated_risk1.yaml ...
include: ../../config/stack/emulated.yaml
nodes:
  - name: mde
    parameters: {artifacts: runs/mde_risk1}
