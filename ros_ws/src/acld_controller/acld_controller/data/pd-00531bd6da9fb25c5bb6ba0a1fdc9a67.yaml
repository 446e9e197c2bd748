format: acld-controller/1
law: pd
dt: 0.005
A:
- [-0.31396000937096896]
B:
- [0.024401603408543273]
C:
- [-379572.1908251279]
D:
- [6485.387199806706]
meta:
  design:
    law: pd
    gamma: null
    full_order: 1
    reduced_order: 1
    kp: 563.6629991112591
    kd: -27.14852951391582
    tau_s: 0.0013210983329482976
    target_hz: 12.047168565924157
    damping_target: 0.03226266251734322
    options: {target_hz: 12.047168565924157, damping_factor: 3.0, damping_target: null, filter_ratio: 10.0, kp: null, kd: null,
      secant_steps: 6}
    open_loop_modes:
    - {frequency_hz: 12.047168565924157, damping_ratio: 0.010754220839114407}
    - {frequency_hz: 81.87927572558051, damping_ratio: 0.019567593125474753}
    - {frequency_hz: 252.9602347931218, damping_ratio: 0.027878096482395733}
    closed_loop_modes:
    - {frequency_hz: 12.051433824701352, damping_ratio: 0.03226584424901872}
    - {frequency_hz: 82.36164822419892, damping_ratio: 0.013758476022582695}
    - {frequency_hz: 253.00784283410374, damping_ratio: 0.02797606157292622}
    stable: true
    dt: 0.005
    design_time_s: 22.02580675199988
    plant: {n_states: 200, dt: 0.0, source: acld_plant.beam_model, treatment: acld, temperature_c: 20.0, stack: stiff, n_elements: 5}
  design_version: 2
