# Start or end of one trial, with its full ground truth.
# Published by the sim node on /af/trial_events. Positions in the world frame, metres (REP 103:
# x forward from the robot, y to its left, z up).

uint8 START = 0
uint8 END = 1

std_msgs/Header header          # stamp: simulation time of the event; frame_id: "world"
uint8 event                     # START or END
uint32 trial_id
string study                    # "single" | "multi"
string setting                  # "fixed" | "variable"
string action                   # push, poke, move_away, bring_to_mouth, bring_left, bring_right
string object_type              # vertical_cylinder, sphere, horizontal_cylinder
float64 action_angle_deg        # action angle, degrees; -90 puts P1 between robot and object
uint32 seed                     # seed the trial was generated from
float64 sample_period           # seconds between recorded samples (1/10 or 1/16)
builtin_interfaces/Time start_stamp
builtin_interfaces/Time end_stamp       # zero on START
geometry_msgs/Pose object_initial_pose
geometry_msgs/Pose object_final_pose    # equal to the initial pose on START
geometry_msgs/Vector3 effect            # final minus initial object position (zero on START)
bool grasped                    # whether the object was held at the end of a grasp action
