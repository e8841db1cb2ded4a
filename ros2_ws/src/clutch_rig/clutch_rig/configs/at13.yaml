# The 13-DOF automatic-transmission powertrain of Crowther et al. 2004, section 3 (eqs 21-32,
# Tables 3-5), full-throttle 2-3 upshift.  Load with clutch_rig.powertrain.config.load_at13():
# the turbine-torque and road-load sources are generated from the `torque_converter` and
# `vehicle` sections below (speed tables), the initial state is the steady 2nd-gear state.
# Every number the paper does not give is marked ASSUMED with its reason (docs/at13.md).
#
# Coordinates (paper eq 23): 1 turbine, 2 clutch drum, 3 C1 hub, 5 C3 drum, 6 forward sun,
# 7 reverse sun, 8 carrier, 9 ring, 10 differential (turns at ring/propeller-shaft speed: the
# stiffness matrix, eq 24, twists the drive shafts by theta11 - n_FD theta10), 11/13 hubs,
# 12/14 wheels.  4 (C2 hub, J4 = 0) drops out while C2 is applied: drum 2 -k2- forward sun 6.
# fd_crown is a massless helper at n_FD x differential speed (the final-drive crown) so the
# drive shafts k6/k8 can be ordinary shafts; its inertia is folded into J10 = J10A + n_FD^2 J10B.
name: at13
description: Crowther et al. 2004 13-DOF AT powertrain (Table 4), 2-3 upshift, assumed inputs
parameters:
  # (no derived parameters here: overrides replace values, expressions are evaluated in place)
  # ---- Table 4 -------------------------------------------------------------------------
  J1: 0.232        # turbine (+ engine, pump: paper assumption 1), kg m^2
  J2: 7.30e-3      # clutch drum
  J3: 8.10e-3      # C1 clutch hub
  J5: 5.70e-5      # C3 clutch drum (B1 acts on it)
  J6: 2.30e-4      # forward sun
  J7: 2.00e-4      # reverse sun
  J8: 1.70e-2      # planet carrier
  J9: 3.50e-2      # ring
  J10A: 3.43e-3    # final-drive pinion side
  J10B: 5.24e-3    # final-drive crown / differential side
  nFD: 0.3226      # final drive: crown speed / pinion speed
  J11: 1.00        # right hub
  J12: 70.114      # right wheel (half the vehicle)
  J13: 1.00
  J14: 70.114
  k1: 2.06e4       # Nm/rad, turbine - drum (input shaft)
  k2: 4.07e4       # drum - forward sun (through C2)
  k3: 4.84e3       # C1 hub - carrier
  k4: 4.10e5       # C3 drum - reverse sun
  k5: 3.03e5       # ring - differential (output shaft)
  k6: 6.31e3       # drive shafts (k6 = k8)
  k8: 6.31e3
  k7: 25.6e3       # tyres (k7 = k9)
  k9: 25.6e3
  c1: 500.0        # Nms/rad turbine - drum (stands in for the converter)
  c4: 10.0         # reverse sun shaft
  c5: 200.0        # output / propeller shaft
  c7: 700.0        # hub - tyre
  c9: 700.0
  damping: 1.0     # multiplies c1, c5, c7, c9 (0 = the paper's "damping removed" runs)
  ro: 0.0635       # C1 outer radius, m
  ri: 0.051        # C1 inner radius, m
  r_B: 0.0725      # B1 band (drum) radius, m
  beta_B_deg: 320.0  # B1 wrap angle
  r_w: 0.31        # tyre radius, m
  # ---- Ravigneaux tooth ratios (ASSUMED ideal set; Table 3: 1st 2.393, reverse -2.094) --------
  ZR_over_ZSf: 2.393
  ZR_over_ZSr: 2.094
  # ---- C1 (ASSUMED: Ns, piston area; curve choice below) -------------------------------------
  Ns_C1: 8               # 4 friction plates, both faces
  A_C1: 7.5e-3           # piston area, m^2 (F = p A; return spring neglected)
  mu_static_positive: 0.118  # Fig 9 (paper)
  mu_static_negative: 0.15   # Fig 9 (paper)
  neg_mu0: 0.140             # ASSUMED negative curve: kinetic mu at zero slip ...
  neg_slope: -1.0e-4         # ... and its slope, s/rad (docs/at13.md: sensitivity to this)
  # ---- B1 (ASSUMED: servo area, lining friction) ----------------------------------------
  A_B1: 5.0e-3           # servo piston area, m^2 (apply force = p A)
  mu_B1: 0.12            # band lining, kinetic (no data)
  mu_B1_static: 0.13     # band lining, static (8 % above kinetic: clean break-away)
  # ---- C1 apply pressure profile (ASSUMED, calibrated: docs/at13.md) -----------------------
  C1_t_fill: 0.45        # s, end of fill: C1 starts to carry torque (torque phase)
  C1_p_fill: 1.0e5       # Pa, stroke pressure at fill end
  C1_t_tp: 0.69          # s, end of the torque-phase rise
  C1_p_tp: 4.5e5         # Pa, pressure at C1_t_tp
  C1_slope: 2.5e5        # Pa/s, rise over the inertia phase (calibrated: lock at 1.22 s)
  C1_t_ramp: 1.28        # s, final apply ramp (paper: 1.28 s)
  C1_ramp_time: 0.10     # s
  C1_p_line: 1.2e6       # Pa, line pressure after the ramp
  # ---- B1 release profile (ASSUMED, calibrated) ---------------------------------------------
  B1_p_hold: 1.0e6       # Pa, 2nd-gear servo pressure
  B1_t_release: 0.45     # s, release starts with the C1 fill end
  B1_p_release: 1.1e5    # Pa, reached at B1_t_low (calibrated: band slips at 0.69 s)
  B1_t_low: 0.69
  B1_t_off: 0.80         # s, fully released
  # ---- initial state (ASSUMED) ------------------------------------------------------------
  omega_turbine_0: 500.0   # rad/s (4775 rpm) full-throttle 2-3 shift point
inertias:
  - {name: turbine, J: J1}
  - {name: drum, J: J2}
  - {name: c1_hub, J: J3}
  - {name: c3_drum, J: J5}
  - {name: forward_sun, J: J6}
  - {name: reverse_sun, J: J7}
  - {name: carrier, J: J8}
  - {name: ring, J: J9}
  - {name: differential, J: J10A + nFD**2 * J10B}   # J10 as printed
  - {name: right_hub, J: J11}
  - {name: right_wheel, J: J12}
  - {name: left_hub, J: J13}
  - {name: left_wheel, J: J14}
  - {name: fd_crown, J: 0.0}
shafts:
  - {name: k1, a: turbine, b: drum, k: k1, c: damping * c1}
  - {name: k2, a: drum, b: forward_sun, k: k2}
  - {name: k3, a: c1_hub, b: carrier, k: k3}
  # c4 stays in the no-damping runs: the paper's small numerical damper of the rear-sun shaft
  # (assumption 3); it only damps the 13.7 kHz C3-drum/sun mode (zeta ~1), which undamped
  # makes the held band chatter without end (docs/at13.md)
  - {name: k4, a: c3_drum, b: reverse_sun, k: k4, c: c4}
  - {name: k5, a: ring, b: differential, k: k5, c: damping * c5}
  - {name: k6, a: fd_crown, b: right_hub, k: k6}
  - {name: k7, a: right_hub, b: right_wheel, k: k7, c: damping * c7}
  - {name: k8, a: fd_crown, b: left_hub, k: k8}
  - {name: k9, a: left_hub, b: left_wheel, k: k9, c: damping * c9}
gears:
  # Willis relations (powertrain/ravigneaux.py): sum(coef * omega) = 0
  - {name: willis_reverse, terms: [[reverse_sun, 1 / ZR_over_ZSr], [carrier, -(1 + 1 / ZR_over_ZSr)],
                                        [ring, 1]]}
  - {name: willis_forward, terms: [[forward_sun, -1 / ZR_over_ZSf], [carrier, -(1 - 1 / ZR_over_ZSf)],
                                        [ring, 1]]}
  - {name: final_drive, terms: [[differential, nFD], [fd_crown, -1]]}
frictions:
  - name: C1
    kind: clutch
    a: drum
    b: c1_hub
    geometry: {ro: ro, ri: ri, surfaces: Ns_C1}
    # the positive curve (manufacturer's, Fig 9); load_at13(friction="negative") swaps in the other
    friction: {type: table, slip: [0, 0.5, 2, 5, 10, 25, 50, 100, 200, 300, 400, 600],
               mu: [0.110, 0.118, 0.124, 0.127, 0.129, 0.131, 0.133, 0.136, 0.140, 0.144, 0.147,
                    0.152]}
    mu_static: mu_static_positive
    pressure: {type: piecewise_linear,
               times: [0, C1_t_fill, C1_t_fill, C1_t_tp, C1_t_ramp, C1_t_ramp + C1_ramp_time],
               values: [0, 0, C1_p_fill, C1_p_tp, C1_p_tp + C1_slope * (C1_t_ramp - C1_t_tp),
                       C1_p_line]}
    area: A_C1
    input: C1
  - name: B1
    kind: band
    a: c3_drum
    b: ground
    # energized while the drum turns forward (the 2-3 upshift direction, paper eq 28 text)
    geometry: {radius: r_B, wrap_angle_deg: beta_B_deg, energizing_direction: 1}
    friction: {type: constant, mu: mu_B1}
    mu_static: mu_B1_static
    pressure: {type: piecewise_linear,
               times: [0, B1_t_release, B1_t_low, B1_t_off],
               values: [B1_p_hold, B1_p_hold, B1_p_release, 0]}
    area: A_B1
    input: B1
friction_curves:
  # Fig 9 shapes (numbers not printed: ASSUMED).  slip in rad/s (|omega_drum - omega_hub|).
  positive:   # manufacturer's, positively sloped, steep near zero; mu_static 0.118
    slip: [0, 0.5, 2, 5, 10, 25, 50, 100, 200, 300, 400, 600]
    mu: [0.110, 0.118, 0.124, 0.127, 0.129, 0.131, 0.133, 0.136, 0.140, 0.144, 0.147, 0.152]
    mu_static: mu_static_positive
  negative:   # assumed by the paper, negatively sloped; mu_static 0.15.  ASSUMED: slope
    # -1e-4 s/rad (the magnitude of section 2's mu'), kinetic mu(0) 7 % below static as for the
    # positive curve (0.110 / 0.118) -- with mu(0) = mu_static the lock is marginal (docs)
    slip: [0, 50, 100, 200, 300, 400, 600]
    mu: [neg_mu0, neg_mu0 + 50 * neg_slope, neg_mu0 + 100 * neg_slope, neg_mu0 + 200 * neg_slope,
         neg_mu0 + 300 * neg_slope, neg_mu0 + 400 * neg_slope, neg_mu0 + 600 * neg_slope]
    mu_static: mu_static_negative
sources:
  - {name: turbine_torque, node: turbine, generated: torque_converter}
  - {name: road_load_right, node: right_wheel, gain: -1, generated: vehicle}
  - {name: road_load_left, node: left_wheel, gain: -1, generated: vehicle}
torque_converter:
  # ASSUMED: a 4.0 L six-cylinder full-throttle curve and a typical 3-element converter
  engine: {speed_rpm: [800, 1500, 2000, 2500, 3000, 3500, 4000, 4500, 5000, 5500, 6000, 6500],
           torque: [250, 320, 345, 365, 375, 370, 360, 345, 320, 285, 230, 0]}
  converter:
    sr: [0.0, 0.2, 0.4, 0.6, 0.7, 0.8, 0.85, 0.9, 0.95, 0.98, 1.0]
    K_rpm: [125, 126, 130, 140, 150, 168, 185, 215, 290, 450, 2000]   # rpm / sqrt(Nm)
    TR: [2.10, 1.85, 1.60, 1.35, 1.22, 1.08, 1.00, 1.00, 1.00, 1.00, 1.00]
  table: {speed_max: 800.0, step: 4.0}   # turbine-speed grid of the generated source, rad/s
vehicle:
  # mass from J12 = m r_w^2 / 2 (powertrain/vehicle.py); ASSUMED sedan aero / rolling values
  rolling_resistance: 0.015
  drag_coefficient: 0.33
  frontal_area: 2.2
  air_density: 1.2
initial:
  stuck: [B1]
  # speeds and twists: steady (uniformly accelerating) 2nd gear, computed by load_at13()
