"""Identification of a robot's dynamic parameters from what it logs (encoder positions, motor
currents): the joint-torque regressor and its base parameters (:mod:`.regressor`), friction
(:mod:`.friction_fit`), the estimate (:mod:`.estimate`), a physically consistent set of link
inertials (:mod:`.consistent`), the measured data (:mod:`.data`) and the written robot file
and report (:mod:`.output`). docs/calibration.md walks through it."""
