# The paper's reference case (Yue et al. 2023, Table 1-3): deployment in space, no target, no
# self-contact (the solver core's reference; with contact.self_enabled it stays in tolerance).
# ROS 2 params-file layout: the CLI reads it, the capture node takes it with --params-file.
# Every key, its unit and allowed range: docs/config.md.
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
      duration_s: 4.0
      record_interval_s: 0.01
    contact:
      self_enabled: false
      friction: 0.2
      skin_m: 0.01
      horizon_s: 0.01
    closing:
      enabled: false
    tether:
      enabled: false
    target:
      enabled: false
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
    environment:
      gravity_mps2: 0.0
      elevation_deg: 90.0
    run:
      seed: 0
      ensemble: 1
    node:
      real_time_factor: 1.0
      step_rate_hz: 100.0
      markers_rate_hz: 30.0
      blocks_rate_hz: 100.0
      metrics_rate_hz: 100.0
      diagnostics_rate_hz: 2.0
      tension_scale_n: 10.0
    log:
      enabled: true
      directory: runs
      flush_s: 1.0
      chunk_kib: 256
