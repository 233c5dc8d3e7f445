# The full twin driven by measured commands: the playback unit replays a recorded run's motor
# torque references in place of the controller. With the packaged table (the controller's
# tau_m_ref of a paper_ctc_twin run) the twin's response is that run's, signal for signal:
#   cosim run twin_replay && cosim compare runs/paper_ctc_twin.mcap runs/twin_replay.mcap
# A robot's own log: `cosim export LOG.mcap --format csv --signals controller.tau_m_ref` (or
# any table with a time column and tau_m_ref[1..6]) and --set playback.file=TABLE.csv.
name: twin_replay
description: the full twin driven by a recorded run's motor torque references (playback)
stop_time: 2.5
units:
  playback:
    fmu: playback.fmu
    step: 1.0e-3
    parameters: {interpolation: hold}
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
