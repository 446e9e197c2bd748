format: acld-controller/1
law: pd
dt: 0.005
A:
- [-0.3332613663454676]
B:
- [0.023727721110985315]
C:
- [650562.41257276]
D:
- [-10590.296860243165]
meta:
  design:
    law: pd
    gamma: null
    full_order: 1
    reduced_order: 1
    kp: -987.6006776777039
    kd: 43.992152804997126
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
    - {frequency_hz: 12.567926776365328, damping_ratio: 0.027379567270013973}
    - {frequency_hz: 83.98707807784281, damping_ratio: 0.014057936476499805}
    - {frequency_hz: 255.21612082129502, damping_ratio: 0.030992716356464223}
    stable: true
    dt: 0.005
    design_time_s: 7.247180493000087
    plant: {n_states: 200, dt: 0.0, source: acld_plant.beam_model, treatment: acpcld, temperature_c: 20.0, stack: stiff, n_elements: 5}
  design_version: 2
