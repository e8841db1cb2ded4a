# Paper section 3.3.2 (Fig 19): negative C1 curve (run the sim with friction:=negative), ramp
# moved to 1.58 s, 200 kPa 80 Hz transient pressure oscillation over 0.25 s (Fig 15).
/**/shift_controller:
  ros__parameters:
    friction: negative
    ramp_at: 1.58
    pressure_burst: "200@80:0.95:0.25"
