format: acld-controller/1
law: hinf
dt: 0.005
A:
- [0.760979993728374, -0.2371330333222794]
- [0.5942707958464393, 0.9191046098293301]
B:
- [-2522.9177658216336]
- [2236.011394221197]
C:
- [-0.4594050804053815, -0.2530987841837789]
D:
- [171.75916350078268]
meta:
  design:
    law: hinf
    gamma: 0.9988193769316432
    gamma_optimal: 0.9792346832663169
    gamma_full_plant: 0.9943507101166409
    gamma_reduced: 5.81410627714396
    gamma_change_percent: 484.71384572772564
    reduced_stabilizes: true
    design_plant_truncation_bound: 1.8119748334440935e-07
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
    - {frequency_hz: 12.632563966635084, damping_ratio: 0.08605473394954787}
    - {frequency_hz: 83.54572708519859, damping_ratio: 0.019752338254699128}
    - {frequency_hz: 255.1641701148084, damping_ratio: 0.03089386334181963}
    stable: true
    dt: 0.005
    actuation_delay_s: 0.002
    design_time_s: 8.295083298999089
    plant: {n_states: 200, dt: 0.0, source: acld_plant.beam_model, treatment: acpcld, temperature_c: 20.0, stack: stiff, n_elements: 5}
  design_version: 2
