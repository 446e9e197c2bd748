format: acld-controller/1
law: hinf
dt: 0.005
A:
- [0.7014331845309497, 0.26430368791176123]
- [-0.596434841917929, 0.9591978125543881]
B:
- [2253.420630804984]
- [1997.722746548902]
C:
- [-0.32800802801042667, 0.23696292014655887]
D:
- [-43.2570389411694]
meta:
  design:
    law: hinf
    gamma: 0.9994957081885931
    gamma_optimal: 0.9798977531260716
    gamma_full_plant: 0.995170733415514
    gamma_reduced: 7.338139347967083
    gamma_change_percent: 637.3749148331502
    reduced_stabilizes: true
    design_plant_truncation_bound: 2.415298892072431e-07
    full_order: 21
    reduced_order: 2
    design_plant_order: 16
    target_hz: 12.047168565924157
    weights: {target_hz: 12.047168565924157, w1_gain: 0.00026913637287789084, w1_damping: 0.5, w2_voltage_v: 200.0, w2_low_ratio: 0.25,
      w2_high_ratio: 2.0, w2_dc_floor: 0.01, w2_hf_floor: 0.001, w3_gain: null, w3_corner_hz: 30.0, disturbance_n: 1.433272859521566,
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
    - [0.00034526698300124393, false]
    - [0.0002903337683112112, false]
    - [0.00026623723942022893, true]
    - [0.0002780245690323954, false]
    - [0.0002720670758290753, false]
    - [0.00026913637287789084, true]
    open_loop_modes:
    - {frequency_hz: 12.047168565924157, damping_ratio: 0.010754220839114407}
    - {frequency_hz: 81.87927572558051, damping_ratio: 0.019567593125474753}
    - {frequency_hz: 252.9602347931218, damping_ratio: 0.027878096482395733}
    closed_loop_modes:
    - {frequency_hz: 11.845966360532158, damping_ratio: 0.07726138167576399}
    - {frequency_hz: 81.87850030048517, damping_ratio: 0.019571300576287476}
    - {frequency_hz: 252.9602975411873, damping_ratio: 0.02788072884493368}
    stable: true
    dt: 0.005
    actuation_delay_s: 0.002
    design_time_s: 12.753267489000791
    plant: {n_states: 200, dt: 0.0, source: acld_plant.beam_model, treatment: acld, temperature_c: 20.0, stack: stiff, n_elements: 5}
  design_version: 2
