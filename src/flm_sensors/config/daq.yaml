# Parameters of `daq` (flm_sensors) for the rig: the two ILD1402-100 lasers' 4-20 mA
# outputs and the servo's trigger line on a serial (microcontroller) DAQ at 1 kHz.
# ros2 run flm_sensors daq --ros-args --params-file config/daq.yaml
# Every parameter is listed in the README (generated from flm_sensors/daq_settings.py).
# Keyed '/**' (every node the file is given to, in any namespace): rcl applies a bare
# 'daq:' key only to a node in the root namespace, and the bringups run daq in /flm, where
# such a key would silently apply nothing. The file is passed to daq alone, so '/**' reaches
# only it; daq refuses to start on a file with no key for it, and warns of any name here it
# does not declare (a typo). README: 'Parameter files'.
/**:
  ros__parameters:
    autostart: true
    backend: "serial"
    rate_hz: 1000.0
    serial.port: "/dev/flm_daq"
    serial.baud: 921600
    serial.channels: 2
    adc.bits: 16
    adc.vref_v: 5.0
    tip.adc_channel: 0
    tip.signal: "current_4_20ma"
    tip.shunt_ohm: 200.0
    tip.range_start_m: 0.05
    tip.range_span_m: 0.1
    tip.port: "/dev/flm_laser_tip"
    mid.adc_channel: 1
    mid.signal: "current_4_20ma"
    mid.shunt_ohm: 200.0
    mid.range_start_m: 0.05
    mid.range_span_m: 0.1
    mid.port: "/dev/flm_laser_mid"
    trigger_bit: 0
    ild1402.baud: 115200
    ild1402.max_step_m: 0.002
    nidaqmx.device: "Dev1"
    nidaqmx.trigger_line: "port0/line0"
    lag_s: 0.002
    stall_s: 0.1
    reconnect_period_s: 0.5
    thread_priority: 0  # 50 on a lab PC given rtprio (docs/realtime.md)
