# A friction-element transition located in time by the simulator.
std_msgs/Header header          # stamp: wall (or /clock) time of publication

uint8 LOCK = 0                  # slip crossed zero and |Tint| <= Tst: element sticks
uint8 BREAK_AWAY = 1            # |Tint| > Tst: stuck element starts slipping
uint8 OPEN = 2                  # normal force fell to zero or below: element opens
uint8 CLOSE = 3                 # normal force became positive: element starts slipping
uint8 REVERSAL = 4              # slip passed through zero with |Tint| > Tst: slips the other way

string element                  # element name, e.g. "C1"
uint8 kind                      # one of LOCK, BREAK_AWAY, OPEN, CLOSE, REVERSAL
float64 sim_time                # simulation time of the transition [s]
float64 shearing_torque         # Tint at the transition [N m]
float64 holding_torque          # Tst at the transition [N m]
