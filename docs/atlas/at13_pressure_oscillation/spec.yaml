# 13-DOF 2-3 upshift (paper section 3.3.1, Figs 13-14): constant C1 apply-pressure oscillation,
# frequency 10-250 Hz x amplitude -> C1-hub acceleration at the forcing frequency, post-lock judder.
title: "13-DOF: C1 pressure-oscillation frequency x amplitude"
description: >
  Positive C1 curve, damping on, C1 apply pressure p(t) (1 + A sin 2 pi f t) from t = 0, dt 1e-4 s,
  events to 1e-6 s.  hub_accel_amplitude: least-squares amplitude of the C1-hub acceleration at f
  from the engagement start (0.45 s) to the first lock; judder_p2p: detrended output-shaft (k5)
  torque peak-to-peak over 0.3 s after lock-up.
model: shift
base:
  friction: positive
  t_end: 1.8
  dt: 1.0e-4
  event_tol: 1.0e-6
  pressure_oscillation: {amplitude_pct: 2.5, frequency_hz: 80}
axes:
  - {param: pressure_oscillation.amplitude_pct, values: [1.0, 2.5, 5.0, 10.0]}
  - {param: pressure_oscillation.frequency_hz, logspace: [10, 250, 25]}
maps:
  - {metric: hub_accel_amplitude, x: pressure_oscillation.frequency_hz,
     y: pressure_oscillation.amplitude_pct, title: "C1-hub acceleration amplitude at f"}
  - {metric: judder_p2p, x: pressure_oscillation.frequency_hz,
     y: pressure_oscillation.amplitude_pct, title: "post-lock judder (output-shaft torque p-p)"}
  - {metric: hub_accel_amplitude, x: pressure_oscillation.frequency_hz,
     title: "C1-hub acceleration amplitude at f (one panel per amplitude)"}
  - {metric: break_aways, x: pressure_oscillation.frequency_hz,
     y: pressure_oscillation.amplitude_pct}
