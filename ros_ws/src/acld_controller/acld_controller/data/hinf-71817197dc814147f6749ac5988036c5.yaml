format: acld-controller/1
law: hinf
dt: 0.005
A:
- [0.9026446306984818, -0.11983744893320611]
- [0.4645375999430729, 0.9243907523853493]
B:
- [-5872.046376591969]
- [11040.971677171367]
C:
- [3.5790593018798207, 2.4347760131155174]
D:
- [5940.318105011394]
meta:
  design:
    law: hinf
    gamma: 1.0001724974101955
    gamma_optimal: 0.98056127197078
    gamma_full_plant: 0.9970858517528683
    gamma_reduced: 8.532079343888446
    gamma_change_percent: 755.7015756355507
    reduced_stabilizes: true
    design_plant_truncation_bound: 2.6249877291427235e-07
    full_order: 20
    reduced_order: 2
    design_plant_order: 15
    target_hz: 6.624046840852502
    weights: {target_hz: 6.624046840852502, w1_gain: 0.01919500837666984, w1_damping: 0.5, w2_voltage_v: 200.0, w2_low_ratio: 0.25,
      w2_high_ratio: 2.0, w2_dc_floor: 0.01, w2_hf_floor: 0.001, w3_gain: null, w3_corner_hz: 30.0, disturbance_n: 0.008069291360451206,
      authority_fraction: 1.0, noise_m: 2.0e-05, gamma_target: 1.0, gamma_tolerance: 0.02, design_order: null, reduced_order: 2}
    w1_selection:
    - [1.0, false]
    - [0.5, false]
    - [0.25, false]
    - [0.125, false]
    - [0.0625, false]
    - [0.03125, false]
    - [0.015625, true]
    - [0.02209708691207961, false]
    - [0.018581361171917516, true]
    - [0.020263118041422026, false]
    - [0.019404028313648188, false]
    - [0.018988239999694824, true]
    - [0.01919500837666984, true]
    open_loop_modes:
    - {frequency_hz: 6.624046840852502, damping_ratio: 0.018330590432579945}
    - {frequency_hz: 46.81376693007564, damping_ratio: 0.027231190098744133}
    - {frequency_hz: 148.14155816360503, damping_ratio: 0.0342931880503856}
    - {frequency_hz: 339.2946918737712, damping_ratio: 0.03634274100866369}
    closed_loop_modes:
    - {frequency_hz: 6.327246270104901, damping_ratio: 0.11157670426048517}
    - {frequency_hz: 46.8085939021874, damping_ratio: 0.027164137316217092}
    - {frequency_hz: 148.1407017315635, damping_ratio: 0.034291926265911286}
    - {frequency_hz: 339.2947426542427, damping_ratio: 0.03634348533020347}
    stable: true
    dt: 0.005
    actuation_delay_s: 0.002
    design_time_s: 17.560297242998786
    plant: {n_states: 200, dt: 0.0, source: acld_plant.beam_model, treatment: acld, temperature_c: 20.0, stack: paper, n_elements: 5}
  design_version: 2
