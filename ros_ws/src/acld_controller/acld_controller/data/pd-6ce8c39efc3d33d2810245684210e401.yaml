format: acld-controller/1
law: pd
dt: 0.005
A:
- [-0.31396000937096896]
B:
- [0.024401603408543273]
C:
- [-361835.5353289441]
D:
- [5866.378480997499]
meta:
  design:
    law: pd
    gamma: null
    full_order: 1
    reduced_order: 1
    kp: 853.2835857664058
    kd: -25.879932585965044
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
    - {frequency_hz: 12.05199707648076, damping_ratio: 0.032265222324071585}
    - {frequency_hz: 81.74592904076417, damping_ratio: 0.011957263213503929}
    - {frequency_hz: 252.91156876833702, damping_ratio: 0.027777095851908195}
    stable: true
    dt: 0.005
    actuation_delay_s: 0.002
    design_time_s: 5.627506691000235
    plant: {n_states: 200, dt: 0.0, source: acld_plant.beam_model, treatment: acld, temperature_c: 20.0, stack: stiff, n_elements: 5}
  design_version: 2
