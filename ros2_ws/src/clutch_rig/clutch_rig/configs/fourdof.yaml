# The 4-DOF clutch system of Crowther et al. 2004, section 2 (Fig 1, eqs 1-11, Table 1).
# 1 engine + flywheel, 2 clutch input (drum), 3 clutch output + gearset (hub), 4 driveline + vehicle.
name: fourdof
description: Crowther et al. 2004 4-DOF clutch system, Table 1 parameters, section 2.3 settings
parameters:
  # Table 1 (nominal parameters)
  J1: 0.2        # kg m^2
  J2: 0.1
  J3: 0.1
  J4: 3.0
  k1: 20600.0    # Nm/rad
  k2: 4840.0
  c1: 0.0        # Nms/rad (absolute dampers, eqs 1-4)
  c2: 0.0
  c3: 0.0
  c4: 0.0
  Ns: 10
  F: 6000.0      # N
  ro: 0.0635     # m
  ri: 0.051
  # section 2.3 simulation settings
  mu0: 0.13            # eq 10 intercept
  mu_slope: 0.0        # eq 10 slope mu' (s/rad); Table 2 uses 0, +-1e-4
  mu_static: 0.13      # not printed for Figs 3-4; assumed = mu0 ("the same static value")
  T1: 200.0            # Nm, engine torque
  T4: 180.0            # Nm, resistance torque
  omega_upper: 630.0   # rad/s, coordinates 1-2
  omega_lower: 210.0   # rad/s, coordinates 3-4
  mu_equilibrium: 0.0881  # initial twist: equilibrium with the sliding torque at this mu
inertias:
  - {name: engine, J: J1}
  - {name: drum, J: J2}
  - {name: hub, J: J3}
  - {name: driveline, J: J4}
shafts:
  - {name: k1, a: engine, b: drum, k: k1}
  - {name: k2, a: hub, b: driveline, k: k2}
  - {name: c1, a: engine, b: ground, k: 0, c: c1}
  - {name: c2, a: drum, b: ground, k: 0, c: c2}
  - {name: c3, a: hub, b: ground, k: 0, c: c3}
  - {name: c4, a: driveline, b: ground, k: 0, c: c4}
frictions:
  - name: clutch
    kind: clutch
    a: drum
    b: hub
    geometry: {ro: ro, ri: ri, surfaces: Ns}
    friction: {type: linear, mu0: mu0, slope: mu_slope}
    mu_static: mu_static
    normal_force: F
    input: clutch
sources:
  - {name: T1, node: engine, torque: T1}
  - {name: T4, node: driveline, torque: T4, gain: -1}
initial:
  omega: {engine: omega_upper, drum: omega_upper, hub: omega_lower, driveline: omega_lower}
  equilibrium_mu: {clutch: mu_equilibrium}
