# What an observer's predictor makes of one window: the action, its parameters and its effect.
# Published on /af/observer_<k>/prediction. Means and spreads are over the ensemble members.

std_msgs/Header header          # stamp copied from the window; frame_id: the frame of the window
uint32 trial_id
int32 viewpoint_deg
string frame_kind               # "af" | "ef"
string object_type
uint32 samples_seen              # window samples past the vicinity entry the prediction rests on (fewer than
                                # the window length: an early prediction from a prefix window)
string[] action_names
float32[] action_scores         # ensemble-mean score per action, same order as action_names
string action                   # recognised action (argmax of action_scores)
float32 confidence              # fraction of ensemble members voting for the recognised action
float64 angle_deg
float64 angle_std_deg
geometry_msgs/Vector3 effect            # predicted object displacement in the window's frame, metres
geometry_msgs/Vector3 effect_std
geometry_msgs/Point object_position     # predicted initial object position, metres
geometry_msgs/Vector3 object_position_std
bool out_of_range               # input outside the range seen in training
