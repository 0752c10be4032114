# The world as the planner, the models and the MDEs see it.
std_msgs/Header header
geometry_msgs/Pose ee_pose      # grasp frame between the fingertips, world frame
float64 gripper_width           # opening between the fingers (m)
ObjectState[] objects
