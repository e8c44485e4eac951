# Hand (gripper) and object positions seen by one observer at one tick.
# Published on /af/observer_<k>/detections, by the depth detector or by the simulator source.
# Positions are in the observer's egocentric frame (frame_id "observer_<k>", levelled, z up), metres.
# A position whose visibility flag is false carries NaN coordinates and must not be used.

std_msgs/Header header
uint64 tick
uint32 trial_id
int32 viewpoint_deg             # -150 ... 180, the actor is 0
string source                   # "sim" | "depth"
geometry_msgs/Point hand
bool hand_visible
uint32 hand_pixels              # pixels of the gripper blob (0 for the sim source)
geometry_msgs/Point object
bool object_visible
uint32 object_pixels            # pixels of the object blob (0 for the sim source)
