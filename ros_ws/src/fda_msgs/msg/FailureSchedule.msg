# Ground truth of a simulated run: its failure schedule, written once into the run's bag (topic
# ground_truth) so that recorded data can be scored later without the scenario file.

std_msgs/Header header      # stamp: when the recording started (ROS time, s)
string scenario             # name of the scenario the run was made from
string[] names              # failure names, one per failure i
uint64[] onsets             # T_i, the onset step of each failure (samples)
string[] profiles           # 'abrupt' | 'incipient'
float64[] alphas            # incipient rate alpha_i (1/sample); unused for abrupt
int64[] origins             # step the incipient exponential counts from; -1: T_i
string[] expressions        # f_i as the scenario's safe expression
uint32[] channels           # output each failure adds to
string[] bank_models        # the post-failure bank model each failure is; '' if none
