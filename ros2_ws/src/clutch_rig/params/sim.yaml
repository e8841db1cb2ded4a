# Parameters of the sim node (ros2 run clutch_rig sim --ros-args --params-file sim.yaml).
# Addressed as /**/sim: the node "sim" in any namespace. "(live)": can be changed while the sim
# runs (ros2 param set /clutch_rig/sim NAME VALUE); the others are read-only (read at start).
/**/sim:
  ros__parameters:
    model: at13                 # at13 | fourdof | path to a network YAML
    friction: positive          # C1 curve of Fig 9: positive | negative
    damping: true               # false: every damper removed (paper's judder runs)
    physics_dt: 1.0e-4          # s, physics step
    event_tol: 1.0e-6           # s, lock / break-away location tolerance
    publish_rate: 1000.0        # Hz, state publication (= loop rate)
    real_time_factor: 1.0       # 0 = as fast as possible (follow /clock)
    command_timeout: 0.5        # wall s without an accepted command before the fallback (0: never) (live)
    timeout_behaviour: profile  # profile | release | hold (live)
    max_pressure: 2.0e6         # Pa, commands above are rejected (live)
    min_turbine_torque: -1000.0 # N m (live)
    max_turbine_torque: 1000.0  # N m (live)
    auto_start: true            # false: wait for ~/start_shift (live)
    duration: 0.0               # s of sim time, then stop advancing (0: forever) (live)
    exit_on_finish: false       # (live)
    diagnostics_rate: 10.0      # Hz (live)
    joint_states_rate: 100.0    # Hz of sim time, sensor_msgs/JointState; publish_rate must be a whole multiple (live)
    spin_margin: 0.0            # s: spin (instead of sleep) this long before each deadline (live)
    cpu_dma_latency: 0          # us, PM QoS wake-up latency request while running (-1: none)
    command_budget: 50          # commands admitted per loop period from each topic's controller, and as many from all others; the rest dropped and counted
    switch_interval: 1.0e-4     # s, the interpreter's GIL switch interval (sys.setswitchinterval) (live)
    thread_priority: 10         # SCHED_FIFO priority of the physics thread while paced (0: normal scheduler; not permitted: logged, normal scheduler)
    peer_check_time: 2.0        # s from start-up: look this long for another sim before publishing
    period_trace: ""            # .npz: every loop period's start, work and miss, written when the sim stops (benchmarks; empty: none)
