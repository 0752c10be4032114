# One object of the world: a rod, the box or the drawer.
string name            # rod_0, rod_1, box, drawer
string kind            # rod | box | drawer
geometry_msgs/Pose pose          # world frame; a rod's axis is its x axis
geometry_msgs/Vector3 size       # extents along the object's own x, y, z axes (m)
float64 joint_position # drawer opening along its slide (m); 0 for other objects
float64 confidence     # perception: 1 = fully observed, lower when occluded or doubtful; 1 for true state
bool held              # perception/true state: the object is between the fingers
