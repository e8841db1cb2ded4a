# 4-DOF rig (paper section 2, Fig 4): +-A % oscillation of the clutch normal force at frequency f,
# mu' = 0, at three static coefficients.  Paper: stick-slip for ~0.15 s at 35.6 Hz and ~0.12 s
# at 88.5 Hz with mu_static = mu0 = 0.13; a higher static coefficient suppresses the 88.5 Hz case.
title: "4-DOF: pressure-oscillation frequency x amplitude at mu_static 0.13 / 0.14 / 0.15"
description: >
  Fig 4 settings (paper section 2.3, configs/fourdof.yaml): F(t) = 6000 (1 + A sin 2 pi f t) N
  from t = 0, mu' = 0, 1.2 s at dt 2e-4 s.  Panels: mu_static.
model: fourdof
base:
  t_end: 1.2
  dt: 2.0e-4
  pressure_oscillation: {amplitude_pct: 10, frequency_hz: 88.5}
axes:
  - {param: set.mu_static, values: [0.13, 0.14, 0.15]}
  - {param: pressure_oscillation.amplitude_pct, linspace: [0, 20, 11]}
  - {param: pressure_oscillation.frequency_hz, linspace: [20, 120, 21]}
maps:
  - {metric: stick_slip_burst_span, x: pressure_oscillation.frequency_hz,
     y: pressure_oscillation.amplitude_pct, title: "main stick-slip burst span"}
  - {metric: stick_slip_span, x: pressure_oscillation.frequency_hz,
     y: pressure_oscillation.amplitude_pct, title: "first lock to final lock"}
  - {metric: break_aways, x: pressure_oscillation.frequency_hz,
     y: pressure_oscillation.amplitude_pct}
