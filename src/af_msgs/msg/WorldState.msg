# Everything a renderer needs to mirror the simulated scene at one tick.
# Published by the sim node on /af/world_state.

std_msgs/Header header          # stamp: simulation time; frame_id: "world"
uint64 tick                     # monotonically increasing sample counter of the sim node
uint32 trial_id                 # trial in progress (0 between trials)
string object_type
string[] joint_names
float64[] joint_positions       # radians (revolute) or metres (prismatic), same order as joint_names
geometry_msgs/Pose object_pose
geometry_msgs/Pose gripper_pose # gripper centre point between the fingers
