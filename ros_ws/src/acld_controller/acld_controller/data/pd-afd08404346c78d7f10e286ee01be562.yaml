format: acld-controller/1
law: pd
dt: 0.005
A:
- [-0.019927647652634873]
B:
- [0.034713098504813925]
C:
- [46955596.321501344]
D:
- [-1538487.8115992108]
meta:
  design:
    law: pd
    gamma: null
    full_order: 1
    reduced_order: 1
    kp: -59639.5106789369
    kd: 7862.714176856826
    tau_s: 0.0024109558330315077
    target_hz: 6.601321389275547
    damping_target: 0.054649290958579504
    options: {target_hz: 6.601321389275547, damping_factor: 3.0, damping_target: null, filter_ratio: 10.0, kp: null, kd: null,
      secant_steps: 6}
    open_loop_modes:
    - {frequency_hz: 6.601321389275547, damping_ratio: 0.0182164303195265}
    - {frequency_hz: 46.5562779597835, damping_ratio: 0.027107756755429976}
    - {frequency_hz: 147.21522575242957, damping_ratio: 0.03420268825623298}
    - {frequency_hz: 337.07003797244454, damping_ratio: 0.03625543990766715}
    closed_loop_modes:
    - {frequency_hz: 6.607301580045946, damping_ratio: 0.05464599314587237}
    - {frequency_hz: 47.06254478567033, damping_ratio: 0.028530123352421242}
    - {frequency_hz: 147.11024161082534, damping_ratio: 0.034281833471778524}
    - {frequency_hz: 337.02426261639346, damping_ratio: 0.03624056968971836}
    stable: true
    dt: 0.005
    design_time_s: 24.827248917999896
    plant: {n_states: 200, dt: 0.0, source: acld_plant.beam_model, treatment: acpcld, temperature_c: 20.0, stack: paper, n_elements: 5}
  design_version: 2
