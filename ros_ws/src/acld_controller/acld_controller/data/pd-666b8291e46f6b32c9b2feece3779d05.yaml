format: acld-controller/1
law: pd
dt: 0.005
A:
- [-0.02165764567698934]
B:
- [0.03465225430929517]
C:
- [-20925206.805194404]
D:
- [682977.91911426]
meta:
  design:
    law: pd
    gamma: null
    full_order: 1
    reduced_order: 1
    kp: 26756.49216957877
    kd: -3486.034970728427
    tau_s: 0.0024026844452599374
    target_hz: 6.624046840852502
    damping_target: 0.054991771297739835
    options: {target_hz: 6.624046840852502, damping_factor: 3.0, damping_target: null, filter_ratio: 10.0, kp: null, kd: null,
      secant_steps: 6}
    open_loop_modes:
    - {frequency_hz: 6.624046840852502, damping_ratio: 0.018330590432579945}
    - {frequency_hz: 46.81376693007564, damping_ratio: 0.027231190098744133}
    - {frequency_hz: 148.14155816360503, damping_ratio: 0.0342931880503856}
    - {frequency_hz: 339.2946918737712, damping_ratio: 0.03634274100866369}
    closed_loop_modes:
    - {frequency_hz: 6.630158375611871, damping_ratio: 0.05498837948368704}
    - {frequency_hz: 47.32804156921052, damping_ratio: 0.028515085146894593}
    - {frequency_hz: 148.03784490536253, damping_ratio: 0.0344032317193953}
    - {frequency_hz: 339.25009389422945, damping_ratio: 0.03634325397490227}
    stable: true
    dt: 0.005
    design_time_s: 6.507880763999765
    plant: {n_states: 200, dt: 0.0, source: acld_plant.beam_model, treatment: acld, temperature_c: 20.0, stack: paper, n_elements: 5}
  design_version: 2
