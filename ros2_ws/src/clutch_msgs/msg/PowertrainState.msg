# State of the simulated powertrain at one instant.
std_msgs/Header header          # stamp: wall (or /clock) time of publication; frame_id unused

# Gear / shift phase of the 2-3 upshift.
uint8 PHASE_UNKNOWN = 0
uint8 PHASE_SECOND_GEAR = 1     # C1 open or slipping with no torque, B1 holding
uint8 PHASE_TORQUE = 2          # C1 slipping and transmitting torque, B1 still holding
uint8 PHASE_INERTIA = 3         # C1 slipping, B1 slipping (ratio changing)
uint8 PHASE_THIRD_GEAR = 4      # C1 stuck (locked)

float64 sim_time                # simulation time since reset [s]
uint8 phase                     # one of the PHASE_* constants

string[] coordinate_names       # names of the inertia coordinates, same order as the arrays below
float64[] angle                 # angular displacement of each coordinate [rad]
float64[] angular_velocity      # angular velocity of each coordinate [rad/s]
float64[] angular_acceleration  # angular acceleration of each coordinate [rad/s^2]

string[] shaft_names            # names of the shafts (springs/dampers), same order as shaft_torque
float64[] shaft_torque          # elastic plus damping torque transmitted by each shaft [N m]
