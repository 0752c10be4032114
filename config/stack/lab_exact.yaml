# The simulated lab with exact cameras: no sensor noise and no mounting error (the cameras sit at
# their design poses, config/calibration/nominal.yaml), for telling perception's share of an
# outcome from the rest. lab.yaml is the default: D435-class cameras with the calibration
# ./mde calibrate estimated.
name: lab_exact
include: lab.yaml
nodes:
  - name: calibration_publisher
    parameters: {calibration_file: config/calibration/nominal.yaml}
  - name: lab
    parameters: {sensor_model: none}
