# Diagnosis of the plant condition at step k against the post-failure model bank (fda_diagnosis).

uint8 NOMINAL=0             # no failure: the nominal controller drives the plant
uint8 ANTICIPATED=1         # the failure matches a model of the post-failure bank
uint8 UNANTICIPATED=2       # a failure no bank model explains: the on-line regulator takes over
uint8 FALSE_ALARM=3         # an alarm that a confirming healthy window revoked

std_msgs/Header header      # stamp: wall-clock time of the diagnosis (ROS time, s)
uint64 step                 # k, the plant sample this diagnosis is computed from
uint8 status                # one of the constants above
string matched_model        # name of the matched bank model; empty unless ANTICIPATED
string[] model_names        # names of the bank models, in bank order
float64[] model_scores      # per-model signature mismatch, same order (plant units^2; lower = better)
