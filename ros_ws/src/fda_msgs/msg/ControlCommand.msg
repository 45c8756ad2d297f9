# Control input u(k) for step k, published by fda_regulator and applied by fda_plant over [k, k+1).

uint8 NOMINAL=0             # the nominal controller drives the plant
uint8 POST_FAILURE=1        # a pre-stored post-failure control action of the model bank
uint8 REGULATOR=2           # the intelligent on-line regulator (NN estimator plus control law)

std_msgs/Header header      # stamp: wall-clock time the command was computed (ROS time, s)
uint64 step                 # k, the plant sample this command answers
float64[] u                 # control input u(k) (plant units, one per input)
float64[] y_desired         # desired output y_d(k+1) this command aims at (plant units)
uint8 source                # which source computed u: NOMINAL, POST_FAILURE or REGULATOR
string law                  # name of the control law, e.g. 'nominal', 'corrective', 'tde'
