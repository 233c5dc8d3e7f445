"""The twin against MuJoCo and Drake on the same work: paper_ctc_model (Figure 15), 2.5 s.

    python benchmarks/bench_peers.py [--repeats 7] [--stop-time 2.5] [--engines twin,mujoco,drake]

Needs the optional ``bench`` extra (``pip install -e ".[bench]"``: mujoco, drake). The work, in
each engine as equivalent as it allows:

- the arm: the mechanics FMU's URDF (``cosim.urdf.to_urdf`` of the robot file), gravity
  -9.81 z, no joint limits, the rotors' inertia J_m n^2 as joint armature (MuJoCo
  ``dof_armature``, Drake's actuator rotor inertia and gear ratio);
- the computed-torque law of the controller unit at 1 kHz, written in Python as a user of the
  engine would (the engine's own inverse dynamics, numpy around it): the motor encoders'
  quantisation (2**20 counts per motor revolution), the speed by backward difference, the
  Eq. 23/35 reference, Eq. 34 with Kp = 100, Kd = 20 and the Eq. 32 friction (tanh-smoothed
  Coulomb + viscous) at the estimated speed, the ideal drives' peak-torque clip; the torque is
  held over the 1 ms step;
- the joint friction Coulomb + viscous (Eq. 24): in the twin the drivetrain's tanh-smoothed
  curve, integrated implicitly in its slope; in MuJoCo ``frictionloss`` (a Coulomb constraint,
  not smoothed) and ``damping``; in Drake only the viscous part (joint damping: Drake has no
  joint Coulomb friction);
- the integrator at 1 ms: the twin ROS34PW2 (3rd order, implicit in the friction slope),
  MuJoCo its default semi-implicit Euler (implicit in the damping), Drake's discrete plant
  (SAP, first order).

Timed: the wall time of the stepping loop alone (the twin: the master's loop of ``cosim run``,
which also records every signal to MCAP, and the wait after it until the recorder's writer
thread has written every step; the peers: a Python loop of controller + engine step that keeps
q of every step), the engines one after the other in each of ``--repeats`` rounds
(rotating which goes first), medians, and the ratios to MuJoCo's median (to the twin's
without MuJoCo); of that, the
plant's own steps (``mj_step``, ``AdvanceTo``, the mechanics' fmi2DoStep). Then, once, the
trajectories with friction off (the law without its friction term): max |q - q_twin| per
joint over the run, next to the tracking error, and with friction on the tracking error of
each engine. The recorded run, the bare loop and the recording's cost per step (their
difference) are printed side by side. The machine, the load average and the host's Python speed
(``support.pyspeed``: a fixed pure-Python loop, us; larger is slower) before and after are
printed, so that ratios from different hosts can be read.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

try:
    import cosim  # noqa: F401
except ImportError:  # run from a checkout without installing
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from machine import CtrlCBetweenRuns, machine_info, run_main  # noqa: E402
from master.observer import Observer  # noqa: E402
from support.pyspeed import ROUNDS, python_speed_us  # noqa: E402

PYSPEED = f"a fixed pure-Python loop of {ROUNDS} iterations, support/pyspeed.py"

SCENARIO = "paper_ctc_model"
STEP = 1e-3  # s: every unit's step and the controller's sample time in paper_ctc_model
FRICTION_OFF = ("drivetrain.friction_model=none", "controller.friction_feedforward=none")


class Work:
    """What every engine simulates, from the robot file and the controller unit's defaults."""

    def __init__(self, stop_time: float):
        from cosim.robot import load_robot
        from cosim.urdf import to_urdf

        robot = load_robot()
        paper = robot.paper
        self.robot = robot
        self.urdf = to_urdf(robot)
        self.steps = int(round(stop_time / STEP))
        self.n = robot.gear_ratio.copy()
        self.armature = robot.armature.copy()
        self.J_m = robot.motors.J_m.copy()
        self.tau_m_peak = robot.motors.tau_peak.copy()
        self.T_C = robot.friction.T_C.copy()
        self.f_v = robot.friction.f_v.copy()
        self.w_coul = robot.friction.w_brk / 10.0  # Eq. 26, as the twin's coulomb_viscous
        self.resolution = 2 * np.pi / 2**robot.drive.encoder_bits  # rad, motor side
        motion = paper["ctc_motion"]
        self.theta0 = np.deg2rad(motion["theta0_deg"])
        self.thetar = np.deg2rad(motion["thetar_deg"])
        self.T_motion = float(motion["T"])
        from fmu_sources.controller import KD_1_S, KP_1_S2  # the controller's start values

        self.kp = np.full(6, KP_1_S2)
        self.kd = np.full(6, KD_1_S)


class ComputedTorque:
    """The controller unit's computed-torque law in Python, sampled every STEP; the engine's
    inverse dynamics ``inverse(q, qd, v) -> M(q) v + c(q, qd) + g(q)`` (armature included);
    the friction term (Eq. 32) with the Coulomb torques ``T_C`` and viscous coefficients
    ``f_v`` of the engine's plant (None: no friction term)."""

    def __init__(self, work: Work, inverse, T_C=None, f_v=None):
        self.w = work
        self.inverse = inverse
        self.friction = T_C is not None
        self.T_C, self.f_v = T_C, f_v
        self.q_prev = work.theta0.copy()  # the encoder's sample at t = 0 (q0 = theta0)
        self.err_max = np.zeros(6)

    def __call__(self, t: float, q_meas: np.ndarray) -> np.ndarray:
        w = self.w
        q = np.round(w.n * q_meas / w.resolution) * w.resolution / w.n  # encoder
        qd = (q - self.q_prev) / STEP  # backward difference
        self.q_prev = q
        s = min(max(t / w.T_motion, 0.0), 1.0)  # Eq. 23 / 35 (sine blend)
        angle = 2 * np.pi * s
        b = s - np.sin(angle) / (2 * np.pi)
        db = (1 - np.cos(angle)) / w.T_motion if 0 < s < 1 else 0.0
        ddb = 2 * np.pi * np.sin(angle) / w.T_motion**2 if 0 < s < 1 else 0.0
        q_d, qd_d, qdd_d = w.theta0 + w.thetar * b, w.thetar * db, w.thetar * ddb
        err = q_d - q
        np.maximum(self.err_max, np.abs(err), out=self.err_max)
        v = qdd_d + w.kp * err + w.kd * (qd_d - qd)  # Eq. 34
        tau = self.inverse(q, qd, v)
        if self.friction:  # Eq. 32 at the estimated speed
            tau = tau + self.T_C * np.tanh(qd / w.w_coul) + self.f_v * qd
        return np.clip(tau / w.n, -w.tau_m_peak, w.tau_m_peak) * w.n  # ideal drives, gear


# ---- the engines: each returns (loop wall s, q per step (steps + 1, 6), max |err| per joint,
# the wall s of the plant's own steps in the loop: mj_step, AdvanceTo, the mechanics' doStep) --


def run_twin(work: Work, friction: bool, workdir: Path):
    from cosim.app.locations import fmu_search
    from cosim.app.verify import scenario_path
    from master.mcap_info import read_unit_channel
    from master.run import run_scenario

    out = workdir / f"twin_{int(friction)}.mcap"
    summary = run_scenario(
        scenario_path(SCENARIO),
        out,
        () if friction else FRICTION_OFF,
        stop_time=work.steps * STEP,
        fmu_search=fmu_search(),
        progress=False,
    )
    if summary.interrupt_pending:  # Ctrl-C in the run's last batch: it finished all the same
        raise KeyboardInterrupt
    _, fields = read_unit_channel(out, "/mechanics")
    _, ctl = read_unit_channel(out, "/controller")
    return (
        summary.wall_recorded_s,  # the loop, and the wait until every step was written
        fields["q"],
        np.abs(ctl["err"]).max(axis=0),
        summary.do_step_s["mechanics"],
    )


class _KeepQ(Observer):
    """Observer of the master that keeps the mechanics' q of every step (as the peers' loops
    do), in numpy per batch."""

    def __init__(self, steps: int):
        self.q = np.empty((steps + 1, 6))
        self.rows = 0

    def reads(self, sim) -> dict[str, list[str]]:
        return {"mechanics": [f"q[{i}]" for i in range(1, 7)]}

    def on_start(self, sim) -> None:
        names = sim.units["mechanics"].output_names
        self.columns = [names.index(f"q[{i}]") for i in range(1, 7)]

    def on_output(self, unit, t_ns, outputs) -> None:
        if unit == "mechanics":
            self.q[self.rows] = outputs[self.columns]
            self.rows += 1

    def on_batch(self, batch) -> None:
        rows = batch.rows_of("mechanics")
        start = batch.slices["mechanics"].start
        block = batch.snapshots[np.ix_(rows, [start + c for c in self.columns])]
        self.q[self.rows : self.rows + len(rows)] = block
        self.rows += len(rows)

    def on_progress(self, t_ns) -> None:
        pass

    def on_finish(self, sim, error) -> None:
        pass


def run_twin_loop(work: Work, friction: bool):
    """The master's stepping loop of the same scenario with no recorder (the observer keeps q
    only): what the units and the master cost, without writing the MCAP file."""
    from cosim.app.locations import fmu_search
    from cosim.app.verify import scenario_path
    from master.fmu import FmuUnit
    from master.scenario import load_scenario, to_ns
    from master.schedule import Simulation
    from master.system import require_system

    scenario = load_scenario(
        scenario_path(SCENARIO),
        [] if friction else list(FRICTION_OFF) + [f"stop_time={work.steps * STEP!r}"],
    )
    system = require_system(scenario, list(fmu_search()), [])
    units = {name: FmuUnit(system.descriptions[name], name) for name in scenario.model.units}
    keep = _KeepQ(work.steps)
    sim = Simulation(system, units, [keep])
    try:
        sim.initialize(scenario.model.stop_time)
        sim.run(to_ns(work.steps * STEP))
        return sim.timing.wall_loop_s, keep.q, None, sim.timing.do_step_s["mechanics"]
    finally:
        sim.close()


def mujoco_model(work: Work, friction: bool):
    import mujoco

    # MuJoCo's options for a URDF: no geoms from the visuals, keep every body
    head, sep, rest = work.urdf.partition("<robot ")
    tag, close, body = rest.partition(">")
    urdf = (
        head + sep + tag + close + '<mujoco><compiler discardvisual="true" '
        'fusestatic="false" balanceinertia="false"/></mujoco>' + body
    )
    model = mujoco.MjModel.from_xml_string(urdf)
    model.opt.timestep = STEP
    model.jnt_limited[:] = 0
    model.dof_armature[:] = work.armature
    if friction:
        model.dof_frictionloss[:] = work.T_C
        model.dof_damping[:] = work.f_v
        # a hard Coulomb constraint: the default (0.02 s time constant, impedance 0.9-0.95)
        # slips at half the friction torque on the wrist
        model.dof_solref[:] = (2 * STEP, 1.0)
        model.dof_solimp[:] = (0.99, 0.999, 0.001, 0.5, 2.0)
    return model


def run_mujoco(work: Work, friction: bool, integrator: str = "Euler"):
    import mujoco

    plant = mujoco_model(work, friction)
    plant.opt.integrator = getattr(mujoco.mjtIntegrator, f"mjINT_{integrator.upper()}")
    ctl_model = mujoco_model(work, False)  # the controller's model: no friction inside
    data, ctl = mujoco.MjData(plant), mujoco.MjData(ctl_model)

    def inverse(q, qd, v):
        ctl.qpos[:], ctl.qvel[:], ctl.qacc[:] = q, qd, v
        mujoco.mj_inverse(ctl_model, ctl)
        return ctl.qfrc_inverse

    law = ComputedTorque(work, inverse, *((work.T_C, work.f_v) if friction else ()))
    data.qpos[:] = work.theta0
    q_log = np.empty((work.steps + 1, 6))
    q_log[0] = data.qpos
    plant_s = 0.0
    start = time.perf_counter()
    for k in range(work.steps):
        data.qfrc_applied[:] = law(k * STEP, data.qpos)
        step_start = time.perf_counter()
        mujoco.mj_step(plant, data)
        plant_s += time.perf_counter() - step_start
        q_log[k + 1] = data.qpos
    return time.perf_counter() - start, q_log, law.err_max, plant_s


def drake_plant(work: Work, friction: bool, time_step: float):
    from pydrake.all import MultibodyPlant, Parser

    plant = MultibodyPlant(time_step=time_step)
    Parser(plant).AddModelsFromString(work.urdf, "urdf")
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("base_link"))
    for i in range(6):
        joint = plant.GetJointByName(f"joint{i + 1}")
        joint.set_position_limits([-np.inf], [np.inf])
        joint.set_velocity_limits([-np.inf], [np.inf])
        if friction:
            joint.set_default_damping(float(work.f_v[i]))
        motor = plant.AddJointActuator(f"motor{i + 1}", joint)
        motor.set_default_rotor_inertia(float(work.J_m[i]))  # reflected: J_m n^2
        motor.set_default_gear_ratio(float(work.n[i]))
    plant.Finalize()
    return plant


def run_drake(work: Work, friction: bool):
    from pydrake.all import MultibodyForces, Simulator

    plant = drake_plant(work, friction, STEP)
    ctl_plant = drake_plant(work, False, 0.0)  # the controller's model
    ctl_context = ctl_plant.CreateDefaultContext()
    forces = MultibodyForces(ctl_plant)

    def inverse(q, qd, v):
        ctl_plant.SetPositions(ctl_context, q)
        ctl_plant.SetVelocities(ctl_context, qd)
        ctl_plant.CalcForceElementsContribution(ctl_context, forces)  # gravity
        return ctl_plant.CalcInverseDynamics(ctl_context, v, forces)

    law = ComputedTorque(work, inverse, *((0.0 * work.T_C, work.f_v) if friction else ()))
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, work.theta0)
    actuation = plant.get_actuation_input_port()
    actuation.FixValue(context, np.zeros(6))
    simulator = Simulator(plant, context)
    simulator.Initialize()
    q_log = np.empty((work.steps + 1, 6))
    q_log[0] = plant.GetPositions(context)
    plant_s = 0.0
    start = time.perf_counter()
    for k in range(work.steps):
        actuation.FixValue(context, law(k * STEP, plant.GetPositions(context)))
        step_start = time.perf_counter()
        simulator.AdvanceTo((k + 1) * STEP)
        plant_s += time.perf_counter() - step_start
        q_log[k + 1] = plant.GetPositions(context)
    return time.perf_counter() - start, q_log, law.err_max, plant_s


ENGINES = {"twin": None, "twin-loop": run_twin_loop, "mujoco": run_mujoco, "drake": run_drake}
LABELS = {
    "twin": "twin (cosim run, recording)",
    "twin-loop": "twin (master loop, no recorder)",
    "mujoco": "MuJoCo + Python controller",
    "drake": "Drake discrete + Python controller",
}


def run(engine: str, work: Work, friction: bool, workdir: Path, ctrl_c: CtrlCBetweenRuns):
    ctrl_c.check()
    if engine == "twin":
        return run_twin(work, friction, workdir)
    return ENGINES[engine](work, friction)


def available(engines: list[str]) -> list[str]:
    """The engines whose packages are installed (the bench extra), saying which are not."""
    modules = {"mujoco": "mujoco", "drake": "pydrake"}
    found = []
    for engine in engines:
        try:
            if engine in modules:
                __import__(modules[engine])
            found.append(engine)
        except ImportError:
            print(f'{engine}: not installed (pip install -e ".[bench]"); left out')
    return found


def recording_cost(recorded: list[float], bare: list[float], steps: int) -> str:
    """The recorded run, the bare loop and the recording's cost per step, side by side
    (medians; the ratio also as the median of the rounds' ratios)."""
    rec, loop = statistics.median(recorded), statistics.median(bare)
    rounds = statistics.median(r / b for r, b in zip(recorded, bare))
    return (
        f"recording every signal: cosim run {rec / steps * 1e6:.1f} us/step, bare loop "
        f"{loop / steps * 1e6:.1f} us/step, recording {(rec - loop) / steps * 1e6:.1f} us/step; "
        f"cosim run / bare loop {rec / loop:.3f} (rounds: {rounds:.3f})"
    )


def fmt(values) -> str:
    return " ".join(f"{v:9.2e}" for v in values)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=7, help="rounds (>= 5 for the median)")
    parser.add_argument("--stop-time", type=float, default=2.5, help="simulated time (s)")
    parser.add_argument("--engines", default="twin,twin-loop,mujoco,drake")
    args = parser.parse_args(argv)
    if not args.stop_time >= STEP:
        parser.error(f"--stop-time {args.stop_time:g}: expected at least one step, {STEP:g} s")
    if args.repeats < 1:
        parser.error(f"--repeats {args.repeats}: expected at least 1")
    with CtrlCBetweenRuns() as ctrl_c:
        return measure(args, ctrl_c)


def measure(args, ctrl_c: CtrlCBetweenRuns) -> int:
    """The benchmark of main's arguments: the report on stdout, 0 (2: no twin among the
    engines)."""
    from cosim.app.locations import build_stale_fmus

    build_stale_fmus()
    engines = available([e.strip() for e in args.engines.split(",") if e.strip()])
    if "twin" not in engines:
        print("the twin must be one of the engines (the ratios are to it)", file=sys.stderr)
        return 2
    versions = []
    if "mujoco" in engines:
        import mujoco

        versions.append(f"mujoco {mujoco.__version__}")
    if "drake" in engines:
        from importlib.metadata import version

        versions.append(f"drake {version('drake')}")
    import pinocchio

    versions.append(f"pinocchio {pinocchio.__version__}")
    print(f"machine: {machine_info(*versions)}")
    print(f"load average before: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    print(f"Python speed before: {python_speed_us():.0f} us ({PYSPEED})")
    work = Work(args.stop_time)
    walls: dict[str, list[float]] = {e: [] for e in engines}
    plants: dict[str, list[float]] = {e: [] for e in engines}
    with tempfile.TemporaryDirectory(prefix="bench_peers_") as tmp:
        workdir = Path(tmp)
        for engine in engines:  # warm-up: imports, FMU loading, caches
            run(engine, work, True, workdir, ctrl_c)
        for r in range(args.repeats):
            order = engines[r % len(engines) :] + engines[: r % len(engines)]
            for engine in order:
                wall, _, _, plant_s = run(engine, work, True, workdir, ctrl_c)
                walls[engine].append(wall)
                plants[engine].append(plant_s)
        print(f"load average after:  {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
        print(f"Python speed after:  {python_speed_us():.0f} us")
        print(
            f"\n{SCENARIO}: {args.stop_time:g} s at 1 ms, stepping-loop wall time, "
            f"median of {args.repeats} alternating rounds"
        )
        base = "mujoco" if "mujoco" in engines else "twin"
        print(
            f"{'engine':<36} {'median s':>9} {'us/step':>8} {'x real time':>11} "
            f"{'/ ' + base:>9}  (median of the rounds' ratios)"
        )
        for engine in engines:
            med = statistics.median(walls[engine])
            rounds = statistics.median(e / b for e, b in zip(walls[engine], walls[base]))
            print(
                f"{LABELS[engine]:<36} {med:9.4f} {med / work.steps * 1e6:8.1f} "
                f"{args.stop_time / med:10.1f}x {med / statistics.median(walls[base]):9.3f}"
                f"  ({rounds:.3f})"
            )
        print(
            "of which the plant's own step (mj_step, AdvanceTo, the mechanics' doStep), us "
            "per step: "
            + ", ".join(
                f"{e} {statistics.median(plants[e]) / work.steps * 1e6:.1f}" for e in engines
            )
        )
        if "twin-loop" in engines:
            print(recording_cost(walls["twin"], walls["twin-loop"], work.steps))
        print(
            "rounds [s]: "
            + "; ".join(f"{e} " + " ".join(f"{w:.4f}" for w in walls[e]) for e in engines)
        )

        print("\ntrajectories, friction off (the law without its friction term), one run each:")
        results = {e: run(e, work, False, workdir, ctrl_c) for e in engines}
        if "mujoco" in engines:  # MuJoCo's 4th-order integrator: the 1 ms Euler's share
            results["mujoco-rk4"] = run_mujoco(work, False, integrator="RK4")
        q_twin = results["twin"][1]
        print(f"{'engine':<36} max |q - q_twin| per joint [rad]")
        for engine, result in results.items():
            print(f"{engine:<36} {fmt(np.abs(result[1] - q_twin).max(axis=0))}")
        print("max |err| (tracking error at the samples) per joint [rad]:")
        for engine, result in results.items():
            if result[2] is not None:
                print(f"{engine:<36} {fmt(result[2])}")
        print("friction on, max |err| per joint [rad] (the engines' friction differs):")
        for engine in engines:
            err = run(engine, work, True, workdir, ctrl_c)[2]
            if err is not None:
                print(f"{engine:<36} {fmt(err)}")
    return 0


if __name__ == "__main__":
    run_main(main)
