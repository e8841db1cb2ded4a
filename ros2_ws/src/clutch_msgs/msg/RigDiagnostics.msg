# Health of the real-time simulation loop.
std_msgs/Header header          # stamp: sim time of publication (the /clock timebase)
float64 sim_time                # simulation time [s]
float64 real_time_factor        # configured factor (0 = as fast as possible)
uint64 steps                    # loop periods run since start (one state publication each)
uint64 deadline_misses          # loop periods whose work ended after the period's absolute deadline
float64 step_time_p50           # median wall time of one loop period's work [s]
float64 step_time_p99           # 99th percentile wall time of one loop period's work [s]
uint64 commands_accepted        # commands that reached the integrator
uint64 commands_rejected        # commands rejected (non-finite, negative, above limit, unknown element)
bool command_timeout            # true while the sim runs its safe fallback after a command timeout
string status                   # free text: "running", "diverged: ...", ...
uint32 state_subscribers        # subscriptions matched by the state publisher (the sim's view)
uint32 event_subscribers        # subscriptions matched by the events publisher
uint32 diagnostics_subscribers  # subscriptions matched by this diagnostics publisher
uint64 commands_not_in_control  # of commands_rejected: sent while another publisher held control of their topic
string pressure_controller      # the publisher in control of cmd/apply_pressure ("node GID"; "" = none)
string torque_controller        # the publisher in control of cmd/turbine_torque ("" = none)
uint32 qos_incompatible         # QoS (or type) incompatibilities seen by the sim's endpoints
uint64 commands_dropped         # commands beyond the per-period budget (command_budget): taken, not decoded, counted
uint32 commands_admitted_peak   # the most commands admitted in one loop period (<= 2 x command_budget)
uint32 commands_waiting_peak    # the most commands waiting at one intake wake-up (<= the command readers' history bound)
