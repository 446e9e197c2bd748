# Base parameter file of one graph session (standard ROS 2 YAML, a section per node name).
# `ros2 run acld_bringup graph --params-file THIS_FILE ...` applies its options (treatment,
# temperature, controller, signal, clock, bag) on top of it and writes the merged file beside
# the bag (BAG.params.yaml); every node is started with `--ros-args --params-file` of that file.
# Units are SI: m, s, N, V; temperatures in degrees C.
acld_beam:
  ros__parameters:
    n_elements: 5
    sensor_noise_m: 2.0e-05      # laser noise per sample (the paper's 20 um accuracy)
    voltage_limit_v: 200.0       # clamp of the applied voltage
    watchdog_timeout_s: 0.1      # 0 V after this long without a command (sample time)
    sample_rate_hz: 200.0
    lockstep_timeout_s: 0.5      # wall time the lockstep beam waits for one sample's inputs
    seed: 1
acld_speaker:
  ros__parameters:
    amplitude_n: 0.004           # sine/impulse peak, white standard deviation
    frequency_hz: 6.64           # sine: the first mode of the ACLD beam at 20 C (paper stack)
    seed: 1
acld_controller:
  ros__parameters:
    design_temperature_c: 20.0   # the designs are made at room temperature, as in the paper
    voltage_limit_v: 200.0
