# The emulated stack with the MDE service serving the MDEs trained from the kept bags
# (docs/results.md, "Trained again from bags kept in the repository") instead of the shipped set.
# Make the artifact first (data/bags/; about 3 minutes):
#   for S in 0 1 2; do ./mde train --bags data/bags/box_train data/bags/box_train2 data/bags/drawer_train \
#     data/bags/drawer_train2 --seed $S --out runs/kept4000/mde_s$S; done
#   ./mde ensemble --members runs/kept4000/mde_s0 runs/kept4000/mde_s1 runs/kept4000/mde_s2 \
#     --val-bags data/bags/box_val data/bags/drawer_val --out runs/kept4000/ensemble
#   ./mde conformal --artifact runs/kept4000/ensemble --method none --calibration-bags data/bags/box_cal \
#     data/bags/drawer_cal --out runs/kept4000/stated
# then: ./mde eval --config bench/stacks/emulated_kept4000.yaml ...
include: ../../config/stack/emulated.yaml
nodes:
  - name: mde
    parameters: {artifacts: runs/kept4000/stated}
