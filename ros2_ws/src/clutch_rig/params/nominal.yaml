# Paper section 3.3.1: nominal full-throttle 2-3 upshift, positive C1 curve, damping on.
/**/shift_controller:
  ros__parameters:
    friction: positive
    damping: true
    ramp_trigger: time
    ramp_at: 0.0                # 0: the model's 1.28 s
    command_rate: 1000.0        # Hz, command publication (steady clock; 80 Hz oscillations need ~1 kHz)
