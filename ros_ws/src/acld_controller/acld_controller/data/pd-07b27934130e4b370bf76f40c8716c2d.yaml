format: acld-controller/1
law: pd
dt: 0.005
A:
- [-0.02165764567698934]
B:
- [0.03465225430929517]
C:
- [-20525190.537073474]
D:
- [657894.2929323809]
meta:
  design:
    law: pd
    gamma: null
    full_order: 1
    reduced_order: 1
    kp: 38272.49566548796
    kd: -3419.3942578068377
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
    - {frequency_hz: 6.630516341630305, damping_ratio: 0.054991769059929654}
    - {frequency_hz: 47.26623262620004, damping_ratio: 0.022199626793949}
    - {frequency_hz: 148.18418631767844, damping_ratio: 0.03492925586372733}
    - {frequency_hz: 339.31477930458675, damping_ratio: 0.036212096750189784}
    stable: true
    dt: 0.005
    actuation_delay_s: 0.002
    design_time_s: 12.08876389299985
    plant: {n_states: 200, dt: 0.0, source: acld_plant.beam_model, treatment: acld, temperature_c: 20.0, stack: paper, n_elements: 5}
  design_version: 2
