# The simulated lab with cameras that behave like real ones (issue 23's sensor model): D435-class
# noise and invalid pixels, and each camera mounted a few millimetres and tenths of a degree off its
# design pose (the world file's cell_seed); the stack is told the calibration ./mde calibrate
# estimated for that cell (config/calibration/emulated.yaml), never the true poses.
name: lab_d435
include: lab.yaml
nodes:
  - name: calibration_publisher
    parameters: {calibration_file: config/calibration/emulated.yaml}
  - name: lab
    parameters: {sensor_model: d435}
