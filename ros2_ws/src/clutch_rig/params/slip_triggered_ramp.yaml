# The final C1 ramp triggered by measured slip speed instead of time.
/**/shift_controller:
  ros__parameters:
    ramp_trigger: slip
    slip_threshold: 10.0        # rad/s
