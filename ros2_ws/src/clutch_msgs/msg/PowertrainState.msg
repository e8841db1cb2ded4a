# State of the simulated powertrain at one instant.
std_msgs/Header header          # stamp: wall (or /clock) time of publication; frame_id unused

# Gear / shift phase of the 2-3 upshift (values of clutch_rig.powertrain.shift.Phase).
uint8 PHASE_SECOND_GEAR = 0     # B1 holds, C1 carries no torque
uint8 PHASE_TORQUE = 1          # B1 holds, C1 slips carrying torque: output torque changes
uint8 PHASE_INERTIA = 2         # B1 slips or is released, C1 slips: ratio changes
uint8 PHASE_THIRD_GEAR = 3      # C1 stuck: all gearset members turn together
uint8 PHASE_NEUTRAL = 4         # neither C1 nor B1 transmits
uint8 PHASE_TIE_UP = 5          # C1 and B1 both stuck
uint8 PHASE_UNKNOWN = 255       # the model is not a 2-3 shift (e.g. the 4-DOF rig)

float64 sim_time                # simulation time since reset [s]
uint8 phase                     # one of the PHASE_* constants

string[] coordinate_names       # names of the inertia coordinates, same order as the arrays below
float64[] angle                 # angular displacement of each coordinate [rad]
float64[] angular_velocity      # angular velocity of each coordinate [rad/s]
float64[] angular_acceleration  # angular acceleration of each coordinate [rad/s^2]

string[] shaft_names            # names of the shafts (springs/dampers), same order as shaft_torque
float64[] shaft_torque          # elastic plus damping torque transmitted by each shaft [N m]
