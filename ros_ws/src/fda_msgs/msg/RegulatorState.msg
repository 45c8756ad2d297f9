# Internal state of the regulator at step k, published by fda_regulator every step.

std_msgs/Header header      # stamp: wall-clock time the state was computed (ROS time, s)
uint64 step                 # k, the plant sample this state belongs to
int64 status_step           # step of the health u(k) acted on (the fault status, or with
                            # chapter VI's diagnosis that): k in lock-step; in real time the
                            # newest in, k - 1 on time, older when late; -1 before any
uint8 source                # ControlCommand source constant applied at this step
string law                  # control law applied: 'nominal', 'first', 'corrective', 'search',
                            # 'tde', 'adrc', or the post-failure bank's
float64[] sliding_surface   # S(k) of (4.4), one per output (plant units/s)
float64[] boundary_layer    # boundary layer thickness phi(k) = eta + epsilon (plant units/s)
float64[] estimator_output  # NN estimate of the failure output f_hat(k) (plant units)
float64[] estimator_error   # identification error f(k) - f_hat(k) (plant units)
bool converged              # true once the on-line estimator met its convergence criterion
int64 convergence_step      # T_c, the step the criterion first held; -1 while not yet
uint32 search_iterations    # gradient-search iterations used for u(k) (count; 0 if no search)
bool inequality_held        # (3.8)/(3.9) held at the searched u(k) (false if no search)
float64 compute_time        # wall time spent computing u(k) (s)
bool emergency              # the plant has left the controllable region (latched)
string emergency_reason     # why: surface bound exceeded, actuator saturated, estimator diverged
bool sensor_fault           # y(k) unusable (NaN, inf, outside plant.output_range): the last
                            # command is held and the estimator is not trained on it
bool estimator_fallback     # the on-line estimator diverged (non-finite weights or output, or
                            # its u(k) beyond the actuator limits too long): nominal control
string fallback_reason      # why and at which step the fallback happened; empty while none
uint32 estimator_restarts   # restarts of the on-line estimator so far: fresh weights fitted on
                            # the recent window after it diverged (count)
string restart_reason       # why and at which step the last restart came; empty while none
