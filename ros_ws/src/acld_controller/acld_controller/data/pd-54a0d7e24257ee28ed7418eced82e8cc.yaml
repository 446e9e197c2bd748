format: acld-controller/1
law: pd
dt: 0.005
A:
- [-0.019927647652634873]
B:
- [0.034713098504813925]
C:
- [46069625.79586453]
D:
- [-1482524.9897993256]
meta:
  design:
    law: pd
    gamma: null
    full_order: 1
    reduced_order: 1
    kp: -85448.44636780774
    kd: 7714.3584203990595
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
    - {frequency_hz: 6.607650121636336, damping_ratio: 0.05464928882052558}
    - {frequency_hz: 47.00714353413112, damping_ratio: 0.02231145410479781}
    - {frequency_hz: 147.25313505845068, damping_ratio: 0.03486848196190333}
    - {frequency_hz: 337.09710140800064, damping_ratio: 0.0361290388264335}
    stable: true
    dt: 0.005
    actuation_delay_s: 0.002
    design_time_s: 24.73047057199983
    plant: {n_states: 200, dt: 0.0, source: acld_plant.beam_model, treatment: acpcld, temperature_c: 20.0, stack: paper, n_elements: 5}
  design_version: 2
