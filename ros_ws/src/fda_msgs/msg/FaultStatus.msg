# Health of the plant at step k, published by the fault detector of fda_diagnosis.

uint8 MEASUREMENT_OK=0            # y(k) finite and inside the sensor's range (plant.output_range)
uint8 MEASUREMENT_NON_FINITE=1    # y(k) NaN or +-inf: a sensor fault, not a plant failure
uint8 MEASUREMENT_OUT_OF_RANGE=2  # y(k) outside plant.output_range (plant units): a sensor fault

std_msgs/Header header      # stamp: wall-clock time of the evaluation (ROS time, s)
uint64 step                 # k, the plant sample this status is computed from
bool alarm                  # true when metric > threshold at this step's evaluation
int64 first_alarm_step      # step of the first alarm of the run; -1 while none has fired
float64 metric              # detection index, e.g. Psi of (3.57): mean square error (plant units^2)
float64 threshold           # alarm threshold lambda (same units as metric)
uint32 window               # evaluation window omega (samples)
string detector             # detector name, e.g. 'tracking_mse' for (3.57)
float64[] y_desired         # desired output y_d(k) the metric compares against (plant units)
uint8 measurement           # class of y(k): one of the MEASUREMENT_* constants above
bool sensor_fault           # true when measurement != MEASUREMENT_OK: y(k) is left out of the
                            # window and alarm, metric are held from the last usable sample
uint32 sensor_fault_steps   # samples with a sensor fault so far in the run (count)
