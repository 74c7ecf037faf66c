# Parameters of `hub_driver` (flm_driver) for the rig: the H54 on the U2D2 adapter.
# ros2 run flm_driver hub_driver --ros-args --params-file config/hub_driver.yaml
# Every parameter is listed in the README (generated from flm_driver/hub_parameters.py).
# Keyed '/**' (every node the file is given to, in any namespace): rcl applies a bare
# 'hub_driver:' key only to a node in the root namespace, and the bringups run hub_driver in /flm, where
# such a key would silently apply nothing. The file is passed to hub_driver alone, so '/**' reaches
# only it; hub_driver refuses to start on a file with no key for it, and warns of any name here it
# does not declare (a typo). README: 'Parameter files'.
/**:
  ros__parameters:
    autostart: true
    port: "/dev/flm_servo"
    baud: 1000000
    servo_id: 1
    model: "auto"
    control_rate_hz: 250.0
    thread_priority: 0  # 50 on a lab PC given rtprio (docs/realtime.md)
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
    trigger_port: 1
    zero_deg: 0.0
    torque_off_on_exit: true
    max_consecutive_failures: 3
    min_silence_s: 0.05
    latency_timer_ms: -1
