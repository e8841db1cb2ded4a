# Paper section 3.3.1 (Fig 14): C1 apply pressure oscillated at 80 Hz, 2.5 % amplitude.
/**/shift_controller:
  ros__parameters:
    friction: positive
    pressure_oscillation: "2.5@80"
