# The network input of one trial as seen by one observer: the hand positions after the hand enters the
# vicinity of the object, expressed in an action frame (af) or an egocentric frame (ef).
# Published on /af/observer_<k>/window, one message per trial and frame kind.

std_msgs/Header header          # frame_id: the observer frame the origin and axes are expressed in
uint32 trial_id
int32 viewpoint_deg
string frame_kind               # "af" | "ef"
string source                   # "sim" | "depth"
string object_type
geometry_msgs/Point[] hand      # window samples in the frame, metres (normally 5)
geometry_msgs/Point origin      # frame origin (the object), in the observer frame
geometry_msgs/Vector3 x_axis    # frame axes as unit vectors in the observer frame
geometry_msgs/Vector3 y_axis
geometry_msgs/Vector3 z_axis
uint32 entry_index              # sample index at which the hand entered the vicinity
uint32 missing_samples          # window samples filled by interpolation
float64 sample_period           # seconds between samples
