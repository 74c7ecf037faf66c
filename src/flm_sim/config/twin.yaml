# Parameters of the `twin` node (flm_sim), the paper's Table 1 rig on the rig's topics.
# ros2 run flm_sim twin --ros-args --params-file config/twin.yaml   (override any with -p)
# Physical parameters come from the preset (config/presets.yaml) plus `overrides`.
# Keyed '/**' (every node the file is given to, in any namespace): rcl applies a bare
# 'twin:' key only to a node in the root namespace, and the bringups run twin in /flm, where
# such a key would silently apply nothing. The file is passed to twin alone, so '/**' reaches
# only it; twin refuses to start on a file with no key for it, and warns of any name here it
# does not declare (a typo). README: 'Parameter files'.
/**:
  ros__parameters:
    preset: nominal
    cable_pairs: 1
    payload_kg: 0.18
    segments: 20
    overrides: [""]
    control_rate_hz: 250.0
    speed: 1.0
    startup_delay_s: 0.0
    wait_for_subscribers_s: 0.0
    autostart_move_at_s: -1.0
    stop_after_s: -1.0
    move.target_deg: 45.0
    move.duration_s: 1.0
    move.shaper: none
    move.shaper_hz: 0.0
    move.shaper_zeta: 0.0
    move.shaper_more_hz: []
    move.shaper_more_zeta: []
    limits.min_deg: -90.0
    limits.max_deg: 90.0
    limits.max_velocity_rad_s: 2.0
    limits.max_acceleration_rad_s2: 10.0
    # controlled moves (a vibration_controller's hub/setpoint_stream; docs/control.md)
    stream.enabled: false
    stream.max_correction_deg: 10.0
    stream.missed_cycles: 2
    stream.tail_s: 1.5
    commands.min_interval_s: 0.2
    trigger_delay_s: 0.0
    laser.tip_x_m: 0.5
    laser.mid_x_m: 0.3
    laser.standoff_m: 0.1
    laser.noise_m: 1.2e-05
    laser.resolution_m: 0.0
    laser.update_rate_hz: 1500.0
    laser.lag_s: 0.002
    noise_seed: 0
    thread_priority: 0  # 50 on a lab PC given rtprio (docs/realtime.md)
