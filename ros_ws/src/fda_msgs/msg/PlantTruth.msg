# Ground truth of a simulated plant at step k (debug topic; a real plant has none), published by
# fda_plant next to each PlantOutput so recorded runs can score estimators and diagnoses.

std_msgs/Header header      # stamp: same as the PlantOutput of this step (ROS time, s)
uint64 step                 # k
float64[] y_true            # noise-free output y(k) (plant units)
float64[] failure_output    # true failure term sum_i beta_i(k-1-T_i) f_i(...) that entered y(k)
                            # (plant units); the target the on-line estimator learns
string[] active_failures    # names of the failures whose profile beta_i is non-zero at this step
