format: acld-controller/1
law: pd
dt: 0.005
A:
- [-0.3332613663454676]
B:
- [0.023727721110985315]
C:
- [618414.1300306484]
D:
- [-9508.131922114644]
meta:
  design:
    law: pd
    gamma: null
    full_order: 1
    reduced_order: 1
    kp: -1497.6306229148756
    kd: 41.8182304715229
    tau_s: 0.0012666923228788745
    target_hz: 12.564609433344952
    damping_target: 0.027379567767957302
    options: {target_hz: 12.564609433344952, damping_factor: 3.0, damping_target: null, filter_ratio: 10.0, kp: null, kd: null,
      secant_steps: 6}
    open_loop_modes:
    - {frequency_hz: 12.564609433344952, damping_ratio: 0.0091265225893191}
    - {frequency_hz: 83.54587296426183, damping_ratio: 0.019755264289609668}
    - {frequency_hz: 255.16434256809026, damping_ratio: 0.0308923178783859}
    closed_loop_modes:
    - {frequency_hz: 12.568378298999392, damping_ratio: 0.027379567243417165}
    - {frequency_hz: 83.37909503707466, damping_ratio: 0.012736112768380282}
    - {frequency_hz: 255.11034588067844, damping_ratio: 0.03079320897093741}
    stable: true
    dt: 0.005
    actuation_delay_s: 0.002
    design_time_s: 16.98141609599952
    plant: {n_states: 200, dt: 0.0, source: acld_plant.beam_model, treatment: acpcld, temperature_c: 20.0, stack: stiff, n_elements: 5}
  design_version: 2
