# States of all friction elements at one instant.
std_msgs/Header header          # stamp: wall (or /clock) time of publication
float64 sim_time                # simulation time since reset [s]
FrictionElementState[] elements # one entry per friction element
