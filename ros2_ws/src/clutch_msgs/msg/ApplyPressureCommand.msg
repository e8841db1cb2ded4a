# Apply-pressure command for one friction element (hardware-in-the-loop input).
std_msgs/Header header          # stamp: time the command was issued
string element                  # element name, e.g. "C1" or "B1"
float64 pressure                # apply pressure [Pa], finite and >= 0
