# paper_ctc_twin with its controller outside the twin: an external unit at a UDP address, its
# client a process of its own (python -m cosim.ctc_client runs controller.fmu's law). Lock-step
# without --realtime: the master waits for each reply. The address is given with
# --set controller.external=udp://127.0.0.1:PORT (docs/external.md).
name: paper_ctc_external
description: computed torque on the full twin, the controller an external process
stop_time: 2.5
units:
  controller:
    external: udp://127.0.0.1:47000
    step: 1.0e-3
    interface:
      inputs:
        q_meas: {size: 6, unit: rad}
        qd_meas: {size: 6, unit: rad/s}
      outputs:
        tau_m_ref: {size: 6, unit: N.m}
        tau_ref: {size: 6, unit: N.m}
        q_ref: {size: 6, unit: rad}
        qd_ref: {size: 6, unit: rad/s}
        qdd_ref: {size: 6, unit: rad/s2}
        err: {size: 6, unit: rad}
        qd_est: {size: 6, unit: rad/s}
    on_miss: stop
  drives:
    fmu: drives.fmu
    step: 1.0e-3
    parameters: {fidelity: averaged}
  drivetrain:
    fmu: drivetrain.fmu
    step: 1.0e-3
    parameters: {friction_model: stribeck}
  mechanics:
    fmu: mechanics.fmu
    step: 1.0e-3
    parameters: {armature: true}
    inputs: {f_ext: [0, 0, 0, 0, 0, 0]}
connections:
  - mechanics.q -> controller.q_meas
  - mechanics.qd -> controller.qd_meas
viewer:
  unit: mechanics
  frames: [link1, link2, link3, link4, link5, link6]
