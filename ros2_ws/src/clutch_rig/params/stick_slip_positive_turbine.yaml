# Paper section 3.3.2 (Fig 20): positive curve, ramp at 1.58 s, the transient pressure
# oscillation and a 10 % turbine-torque oscillation at the turbine's rotating speed.
/**/shift_controller:
  ros__parameters:
    friction: positive
    ramp_at: 1.58
    pressure_burst: "200@80:0.95:0.25"
    turbine_oscillation: 10.0
