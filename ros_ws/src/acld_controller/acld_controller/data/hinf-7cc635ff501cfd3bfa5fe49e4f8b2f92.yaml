format: acld-controller/1
law: hinf
dt: 0.005
A:
- [0.77793039743375, 0.20771025252436676]
- [-0.813214884838059, 0.8160262930674486]
B:
- [2328.5403574518273]
- [3537.671600860699]
C:
- [0.45558479150913916, -0.24783608978962035]
D:
- [-128.43106905966278]
meta:
  design:
    law: hinf
    gamma: 0.9994957081885931
    gamma_optimal: 0.9798977531260716
    gamma_full_plant: 0.9947997817293289
    gamma_reduced: 5.663209624055103
    gamma_change_percent: 469.2813496812751
    reduced_stabilizes: true
    design_plant_truncation_bound: 1.4896991107337832e-07
    full_order: 21
    reduced_order: 2
    design_plant_order: 16
    target_hz: 12.564609433344952
    weights: {target_hz: 12.564609433344952, w1_gain: 0.0004526316223348109, w1_damping: 0.5, w2_voltage_v: 200.0, w2_low_ratio: 0.25,
      w2_high_ratio: 2.0, w2_dc_floor: 0.01, w2_hf_floor: 0.001, w3_gain: null, w3_corner_hz: 30.0, disturbance_n: 0.9722650978505252,
      authority_fraction: 1.0, noise_m: 2.0e-05, gamma_target: 1.0, gamma_tolerance: 0.02, design_order: null, reduced_order: 2}
    w1_selection:
    - [1.0, false]
    - [0.5, false]
    - [0.25, false]
    - [0.125, false]
    - [0.0625, false]
    - [0.03125, false]
    - [0.015625, false]
    - [0.0078125, false]
    - [0.00390625, false]
    - [0.001953125, false]
    - [0.0009765625, false]
    - [0.00048828125, false]
    - [0.000244140625, true]
    - [0.00034526698300124393, true]
    - [0.00041059395276060284, true]
    - [0.00044775588047103087, true]
    - [0.0004675797269036004, false]
    - [0.00045756045754645995, false]
    - [0.0004526316223348109, true]
    open_loop_modes:
    - {frequency_hz: 12.564609433344952, damping_ratio: 0.0091265225893191}
    - {frequency_hz: 83.54587296426183, damping_ratio: 0.019755264289609668}
    - {frequency_hz: 255.16434256809026, damping_ratio: 0.0308923178783859}
    closed_loop_modes:
    - {frequency_hz: 12.396921427506268, damping_ratio: 0.0520073819845303}
    - {frequency_hz: 83.54374717491807, damping_ratio: 0.019747080762636916}
    - {frequency_hz: 255.1636587913689, damping_ratio: 0.030888057395014202}
    stable: true
    dt: 0.005
    design_time_s: 37.63267070100028
    plant: {n_states: 200, dt: 0.0, source: acld_plant.beam_model, treatment: acpcld, temperature_c: 20.0, stack: stiff, n_elements: 5}
  design_version: 2
