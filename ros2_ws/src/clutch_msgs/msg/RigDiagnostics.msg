# Health of the real-time simulation loop.
std_msgs/Header header          # stamp: wall time of publication
float64 sim_time                # simulation time [s]
float64 real_time_factor        # configured factor (0 = as fast as possible)
uint64 steps                    # physics steps taken since start
uint64 deadline_misses          # physics steps that finished after their absolute deadline
float64 step_time_p50           # median wall time of one physics step [s]
float64 step_time_p99           # 99th percentile wall time of one physics step [s]
uint64 commands_accepted        # commands that reached the integrator
uint64 commands_rejected        # commands rejected (non-finite, negative, above limit, unknown element)
bool command_timeout            # true while the sim runs its safe fallback after a command timeout
string status                   # free text: "running", "diverged: ...", ...
