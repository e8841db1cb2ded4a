# State of one friction element (wet clutch or band brake).
uint8 STUCK = 0                 # both sides locked together (stiction)
uint8 SLIPPING = 1              # sliding, torque = kinetic capacity
uint8 OPEN = 2                  # normal force zero or negative: transmits nothing

string name                     # element name, e.g. "C1", "B1"
uint8 state                     # one of STUCK, SLIPPING, OPEN
float64 slip_speed              # angular velocity of side a minus side b [rad/s]
float64 transmitted_torque      # torque actually transmitted from side a to side b [N m]
float64 holding_torque          # static capacity Tst [N m]
float64 shearing_torque         # torque needed to keep it stuck, Tint [N m] (NaN when not computed)
float64 normal_force            # clamping / band apply force [N]
float64 apply_pressure          # apply pressure [Pa]
float64 friction_coefficient    # current friction coefficient [-]
