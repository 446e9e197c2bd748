format: acld-controller/1
law: hinf
dt: 0.005
A:
- [0.9215965067163032, -0.1201839040897399]
- [0.4800881042522758, 0.9023897737025666]
B:
- [5193.067890072562]
- [-11721.923744014219]
C:
- [-3.3202616720117657, -2.3482572658126744]
D:
- [8247.174645330533]
meta:
  design:
    law: hinf
    gamma: 0.9994957081885931
    gamma_optimal: 0.9798977531260716
    gamma_full_plant: 0.9961113022487302
    gamma_reduced: 7.795349237910249
    gamma_change_percent: 682.5781336194236
    reduced_stabilizes: true
    design_plant_truncation_bound: 1.5030244392578008e-07
    full_order: 20
    reduced_order: 2
    design_plant_order: 15
    target_hz: 6.624046840852502
    weights: {target_hz: 6.624046840852502, w1_gain: 0.018988239999694824, w1_damping: 0.5, w2_voltage_v: 200.0, w2_low_ratio: 0.25,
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
    - [0.01919500837666984, false]
    open_loop_modes:
    - {frequency_hz: 6.624046840852502, damping_ratio: 0.018330590432579945}
    - {frequency_hz: 46.81376693007564, damping_ratio: 0.027231190098744133}
    - {frequency_hz: 148.14155816360503, damping_ratio: 0.0342931880503856}
    - {frequency_hz: 339.2946918737712, damping_ratio: 0.03634274100866369}
    closed_loop_modes:
    - {frequency_hz: 6.350074861688232, damping_ratio: 0.10258920529292206}
    - {frequency_hz: 46.8101926709706, damping_ratio: 0.02709419847382466}
    - {frequency_hz: 148.1420993795282, damping_ratio: 0.03428740956903419}
    - {frequency_hz: 339.2949145162795, damping_ratio: 0.036342283294213205}
    stable: true
    dt: 0.005
    design_time_s: 15.367349283999829
    plant: {n_states: 200, dt: 0.0, source: acld_plant.beam_model, treatment: acld, temperature_c: 20.0, stack: paper, n_elements: 5}
  design_version: 2
