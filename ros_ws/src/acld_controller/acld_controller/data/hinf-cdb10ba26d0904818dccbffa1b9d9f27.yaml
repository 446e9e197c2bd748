format: acld-controller/1
law: hinf
dt: 0.005
A:
- [0.8967644858789748, -0.14512999165093818]
- [0.29982394179712, 0.9652149266461985]
B:
- [8184.831108157287]
- [-9417.572071907714]
C:
- [5.8302176966330075, 5.010354311444327]
D:
- [-4238.803520262092]
meta:
  design:
    law: hinf
    gamma: 1.0001724974101955
    gamma_optimal: 0.98056127197078
    gamma_full_plant: 0.9973342052859525
    gamma_reduced: 9.219666608042717
    gamma_change_percent: 824.4310040884724
    reduced_stabilizes: true
    design_plant_truncation_bound: 1.2700682503589495e-07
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
    - {frequency_hz: 6.038210916150263, damping_ratio: 0.14727425100913977}
    - {frequency_hz: 46.55557845420265, damping_ratio: 0.027048846205279246}
    - {frequency_hz: 147.21537650440126, damping_ratio: 0.034200352361482354}
    - {frequency_hz: 337.07011524389696, damping_ratio: 0.03625526435487637}
    stable: true
    dt: 0.005
    design_time_s: 24.305418664999706
    plant: {n_states: 200, dt: 0.0, source: acld_plant.beam_model, treatment: acpcld, temperature_c: 20.0, stack: paper, n_elements: 5}
  design_version: 2
