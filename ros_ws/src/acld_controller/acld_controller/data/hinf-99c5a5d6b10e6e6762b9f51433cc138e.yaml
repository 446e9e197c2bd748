format: acld-controller/1
law: hinf
dt: 0.005
A:
- [0.8960754663084536, 0.1502024081162024]
- [-0.2775858517577279, 0.9715526806503658]
B:
- [-8462.414571747091]
- [-8435.194013470253]
C:
- [-5.995753448905801, 4.927106547468114]
D:
- [545.0410834954886]
meta:
  design:
    law: hinf
    gamma: 0.9994957081885931
    gamma_optimal: 0.9798977531260716
    gamma_full_plant: 0.9968249001641792
    gamma_reduced: 9.436840644205734
    gamma_change_percent: 846.6898993646191
    reduced_stabilizes: true
    design_plant_truncation_bound: 2.6356648523385926e-07
    full_order: 20
    reduced_order: 2
    design_plant_order: 15
    target_hz: 6.601321389275547
    weights: {target_hz: 6.601321389275547, w1_gain: 0.04324718381136975, w1_damping: 0.5, w2_voltage_v: 200.0, w2_low_ratio: 0.25,
      w2_high_ratio: 2.0, w2_dc_floor: 0.01, w2_hf_floor: 0.001, w3_gain: null, w3_corner_hz: 30.0, disturbance_n: 0.0035803363750406244,
      authority_fraction: 1.0, noise_m: 2.0e-05, gamma_target: 1.0, gamma_tolerance: 0.02, design_order: null, reduced_order: 2}
    w1_selection:
    - [1.0, false]
    - [0.5, false]
    - [0.25, false]
    - [0.125, false]
    - [0.0625, false]
    - [0.03125, true]
    - [0.04419417382415922, false]
    - [0.03716272234383503, true]
    - [0.04052623608284405, true]
    - [0.0423204858417779, true]
    - [0.04324718381136975, true]
    - [0.043718114766822226, false]
    open_loop_modes:
    - {frequency_hz: 6.601321389275547, damping_ratio: 0.0182164303195265}
    - {frequency_hz: 46.5562779597835, damping_ratio: 0.027107756755429976}
    - {frequency_hz: 147.21522575242957, damping_ratio: 0.03420268825623298}
    - {frequency_hz: 337.07003797244454, damping_ratio: 0.03625543990766715}
    closed_loop_modes:
    - {frequency_hz: 7.327503191042959, damping_ratio: 0.0902651341605696}
    - {frequency_hz: 46.555535000101386, damping_ratio: 0.027074634201626886}
    - {frequency_hz: 147.21500550058371, damping_ratio: 0.034202984299834614}
    - {frequency_hz: 337.070061816055, damping_ratio: 0.036255603448239436}
    stable: true
    dt: 0.005
    actuation_delay_s: 0.002
    design_time_s: 41.37388673699934
    plant: {n_states: 200, dt: 0.0, source: acld_plant.beam_model, treatment: acpcld, temperature_c: 20.0, stack: paper, n_elements: 5}
  design_version: 2
