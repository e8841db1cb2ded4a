# Turbine (transmission input) torque command; overrides the torque-converter model.
std_msgs/Header header          # stamp: time the command was issued
float64 torque                  # turbine torque [N m], finite
