# 13-DOF 2-3 upshift (paper section 3.3.2, Figs 19-20): C1 friction-curve slope x final-ramp time,
# with and without the transient pressure burst -> break-aways and holding margin.
title: "13-DOF: C1 friction-curve slope x final-ramp time, with and without the burst"
description: >
  Negative C1 curve of configs/at13.yaml with its slope neg_slope (s/rad) swept through zero
  (mu(0) = 0.140, mu_static 0.15), final apply ramp at 1.28 ... 1.58 s, burst 0 or 200 kPa at
  80 Hz from 0.95 s over 0.25 s (the Fig 15 burst), damping on, dt 1e-4 s, events to 1e-6 s.
  Panels: burst amplitude.
model: shift
base:
  friction: negative
  t_end: 2.0
  dt: 1.0e-4
  event_tol: 1.0e-6
  pressure_burst: {kpa: 200, frequency_hz: 80, t0: 0.95, duration: 0.25}
axes:
  - {param: pressure_burst.kpa, values: [0, 200]}
  - {param: ramp_at, linspace: [1.28, 1.58, 7]}
  - {param: set.neg_slope, linspace: [-1.0e-4, 5.0e-5, 16]}
maps:
  - {metric: break_aways, x: set.neg_slope, y: ramp_at, title: "C1 break-aways after first lock"}
  - {metric: min_holding_margin, x: set.neg_slope, y: ramp_at,
     title: "minimum holding margin Tst - |Tint| after first lock"}
  - {metric: stick_slip_span, x: set.neg_slope, y: ramp_at}
  - {metric: lockup, x: set.neg_slope, y: ramp_at, title: "final C1 lock-up time"}
