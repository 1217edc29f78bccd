# A Monte Carlo campaign of the whole mission: the default mission (below, as
# config/default.yaml: 180 s, the closing line, the main tether and the detumble controller)
# plus the dispersions of the hardware and the target in `tethernet_campaign`. Every run draws
# from its own generator seeded by (seed, run index): reproducible, any run re-simulable alone.
# A run counts as a capture when it ends `secured` (closed around the body and held, no wing
# strike; the line closes about 5.5 s after launch); `tethernet report` adds the towed phase:
# the residual rate, the runs detumbled and when, the closest approach, the share asleep.
# `--set solver.duration_s=10` judges the securing alone, at about 1/11 of the cost.
# `tethernet campaign --config config/campaign.yaml --runs 200 --seed 1 --out campaign`
tethernet_campaign:
  runs: 200
  seed: 1
  dispersions:
    launch.block_mass_kg: {distribution: normal, sd: 0.004, min: 0.15, max: 0.19, per_block: true}
    launch.speed_mps: {distribution: normal, sd: 0.5, per_block: true}
    launch.angle_deg: {distribution: normal, sd: 0.5}
    pointing_deg: {distribution: normal, sd: 0.5}
    target.spin_rate_deg_s: {distribution: uniform, min: 10.0, max: 20.0}
    target.spin_axis_x: {distribution: normal, sd: 0.15, min: -1.0, max: 1.0}
    target.spin_axis_y: {distribution: normal, sd: 0.15, min: -1.0, max: 1.0}
    target.distance_m: {distribution: uniform, min: 38.0, max: 42.0}
tethernet_capture:
  ros__parameters:
    net:
      length_m: 16.0
      width_m: 8.0
      mesh_m: 0.8
      subdivisions: 1
      density_kg_m3: 1440.0
      main_diameter_m: 0.0005
      main_modulus_pa: 748.7e+6
      side_diameter_m: 0.002
      side_modulus_pa: 46.2e+6
      towing_diameter_m: 0.002
      towing_modulus_pa: 59.5e+6
      block_circle_diameter_m: 21.2
    launch:
      block_mass_kg: 0.17
      speed_mps: 30.0
      angle_deg: 16.0
      stowed_scale: 0.05
      stowed_jitter_m: 0.005
      cabin_depth_m: 0.4
      unfold_resistance_n: 0.25
    launcher:
      bore_diameter_m: 0.02
      barrel_travel_m: 0.25
      chamber_length_m: 0.05
      propellant_force_j_kg: 9.5e+5
      heat_ratio: 1.25
      secondary_work: 1.05
      shape_chi: 1.0
      shape_lambda: 0.0
      shape_mu: 0.0
      burn_rate_per_s_pa: 2.0e-4
      pressure_exponent: 1.0
      shot_start_pressure_pa: 2.0e+5
      ignition_z: 0.01
    solver:
      dt_s: 0.0
      cfl_fraction: 0.9
      damping_ratio: 0.03
      duration_s: 180.0
      record_interval_s: 0.01
    contact:
      self_enabled: true
      friction: 0.2
      skin_m: 0.01
      horizon_s: 0.01
    target:
      enabled: true
      distance_m: 40.0
      offset_y_m: 0.0
      offset_z_m: 0.0
      body_x_m: 2.0
      body_y_m: 2.0
      body_z_m: 3.0
      mass_kg: 1500.0
      wings_enabled: true
      wing_gap_m: 3.0
      wing_span_m: 6.0
      wing_width_m: 2.0
      wing_thickness_m: 0.05
      spin_axis_x: 0.0
      spin_axis_y: 0.0
      spin_axis_z: 1.0
      spin_rate_deg_s: 15.0
      friction: 0.3
    capture:
      wrap_blocks: 8
      wrap_contact_s: 0.5
      release_s: 1.0
    closing:
      enabled: true
      ring_every: 2
      winch_blocks: all
      diameter_m: 0.001
      modulus_pa: 59.5e+6
      ring_friction: 0.0
      reel_speed_mps: 5.0
      stall_tension_n: 15.0
      min_length_m: 3.0
      trigger: blocks
      delay_s: 0.5
      trigger_blocks: 8
      closed_speed_fraction: 0.05
    tether:
      enabled: true
      diameter_m: 0.002
      modulus_pa: 59.5e+6
      bridle_radius_m: 1.6
      brake_force_n: 0.5
      tension_limit_n: 30.0
      tension_setpoint_n: 10.0
      winch_speed_mps: 3.0
      min_length_m: 20.0
      setpoint_min_n: 1.0
    chaser:
      mass_kg: 500.0
      size_m: 1.5
      recoil: true
      max_force_n: 40.0
      max_torque_nm: 10.0
      safe_distance_m: 20.0
    towing:
      delay_s: 2.0
      ramp_s: 2.0
      force_n: 10.0
      net_model: full
      sleep_speed_mps: 0.05
      sleep_hold_s: 0.5
      sleep_tension_margin: 0.1
      wake_tension_fraction: 0.25
      wake_tension_n: 2.0
      wake_angle_deg: 45.0
      bridle_wander_m: 0.0
      bridle_wander_period_s: 51.7
      bridle_wander_damping: 0.05
      bridle_give_m_per_n: 0.0
      bridle_give_lag_s: 1.0
      bridle_give_below_deg_s: 6.0
      bridle_give_limit_m: 0.146
    detumble:
      enabled: true
      done_rate_deg_s: 0.0
      mean_tension_n: 15.5
      tension_swing_n: 14.0
      swing_speed_mps: 0.02
      hold_gain_per_s2: 0.01
      hold_damping_per_s: 0.15
      attitude_gain_per_s2: 0.05
      attitude_damping_per_s: 0.5
    environment:
      gravity_mps2: 0.0
      elevation_deg: 90.0
    run:
      seed: 0
      ensemble: 1
    sensors:
      enabled: false
      rate_hz: 10.0
      latency_s: 0.1
      seed: 0
      position_noise_m: 0.05
      position_bias_m: 0.02
      attitude_noise_rad: 0.01
      attitude_bias_rad: 0.005
      velocity_noise_mps: 0.01
      velocity_bias_mps: 0.0
      rate_noise_rad_s: 0.002
      rate_bias_rad_s: 0.001
    node:
      real_time_factor: 2.0
      step_rate_hz: 100.0
      markers_rate_hz: 30.0
      asleep_markers_rate_hz: 2.0
      blocks_rate_hz: 100.0
      asleep_blocks_rate_hz: 10.0
      metrics_rate_hz: 100.0
      diagnostics_rate_hz: 2.0
      tension_scale_n: 10.0
      state_rate_hz: 100.0
      lockstep: false
      step_periods: 1
      command_timeout_s: 0.5
      command_fallback: builtin
    log:
      enabled: true
      directory: runs
      flush_s: 1.0
      chunk_kib: 256
      max_bag_duration_s: 0.0
      max_bag_size_mb: 0.0
