# Measured plant output y(k) at step k, published by fda_plant.
# The units of y and u are those of the plant model named in the scenario
# (NARMA plants: dimensionless; three tanks: y in m, u in m^3/s; DC motor: y in rpm, u in V).

uint8 NO_COMMAND=0          # command_mode of the initial sample: nothing applied yet
uint8 COMMANDED=1           # u_applied is the regulator's command for step k-1 (after limits)
uint8 HELD=2                # real-time: that command came late; the last applied input is held
uint8 SAFE=3                # commands lost for more than command_loss_periods periods: the
                            # plant's configured safe command (zero or the last command held)

std_msgs/Header header      # stamp: wall-clock time the sample was taken (ROS time, s)
uint64 step                 # k, the sample index; step 0 is the initial condition
float64 dt                  # sampling period Delta t of the plant (s)
float64[] y                 # measured output y(k), noise included (plant units, one per output)
float64[] u_applied         # input u(k-1) that produced y(k), after actuator limits (plant units)
int64 command_step          # step index of the command applied over [k-1, k); -1 if none (initial
                            # sample, or a held command after a deadline miss in real-time mode)
uint64 deadline_misses      # real-time mode: commands late so far (count); always 0 in lock-step
uint64 late_ticks           # real-time mode: ticks of the plant itself more than half a period
                            # late so far (count); the timer skips the slots it missed
bool final                  # true on the last sample of the run (k == steps)
uint8 command_mode          # how u_applied was chosen: one of the constants above
uint64 safe_steps           # steps the safe command was applied so far (count)
uint64 foreign_commands     # commands rejected so far because their publisher is not the
                            # configured regulator node (count)
uint64 unverified_commands  # commands dropped so far because the graph did not name their
                            # publisher within the verification timeout (count); a command of
                            # a publisher still being discovered waits for it, and counts here
                            # only if it never is
uint64 rejected_commands    # commands rejected so far as malformed: wrong number of inputs (count)
