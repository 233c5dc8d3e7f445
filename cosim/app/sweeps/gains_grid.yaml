# The PD gains of Eq. 34 on a grid (3 x 3 = 9 variants) with a 5 kg payload that the
# controller knows (model_payload_mass) and the plant carries: the tracking error per joint
# against Kp and Kd. A shorter motion window keeps it quick.
#
#   cosim sweep sweeps/gains_grid.yaml --stop-time 1.0
name: gains_grid
description: Kp x Kd grid with a known 5 kg payload
scenario: ../scenarios/paper_ctc_twin.yaml
stop_time: 2.5
overrides:
  - mechanics.payload_mass=5.0
  - controller.model_payload_mass=5.0
axes:
  controller.kp: {range: [25.0, 400.0], num: 3, scale: log}
  controller.kd: [10.0, 20.0, 40.0]
