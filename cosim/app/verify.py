"""``cosim verify``: the co-simulation's coupling error against the monolithic reference.

For each scenario (default: paper_ctc_twin and twin_ctc_elastic):

1. the co-simulation at the scenario's own rates and the reference (:mod:`cosim.app.reference`,
   Radau at rtol 1e-10) over the same horizon: max |q_cosim - q_ref| per joint on the
   controller's sample grid (target <= 1e-3 rad);
2. a convergence table: the co-simulation again with every unit's communication step divided
   by 2, 5 and 10 (``--set unit.step=...``); the controller's sample time and the drives' PWM
   stay as they are (physics, not numerics). The drives need whole PWM periods, so their step
   is never below 1/f_pwm (1e-4 s at 10 kHz): a factor that would go below is clamped there
   and the table says so. Target: the 10x row's error >= 5x smaller than the default's;
3. the energy balance of the default-rate run, from its recorded signals: the energy drawn
   from the DC bus (drives e_dc) against the change of the links' kinetic + potential energy
   and the rotors' kinetic energy (mechanics e_kin, e_pot, e_rotor; elastic: drivetrain
   e_rotor, e_spring) plus the friction loss (the drivetrain's p_friction, trapezoidal
   integral over its samples) and the copper loss (drives e_copper); target: the residual
   within 1 % of the DC energy. The reference's own balance (its energy quadratures) is
   printed next to it, with the magnetic energy the recorded terms leave out.

Results go to a JSON file (default runs/verify.json).
"""

from __future__ import annotations

import json
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from cosim.app.reference import ReferenceResult, config_from_scenario, simulate
from support.atomic import write_text

SCENARIOS = ("paper_ctc_twin", "twin_ctc_elastic")
ERROR_BOUND_RAD = 1e-3
MIN_SHRINK = 5.0  # for a 10x smaller step
ENERGY_BOUND = 0.01  # of the DC-bus energy
# below this the co-simulation's error is the reference's own (1.2e-12 rad measured between
# rtol 1e-10 and 1e-12, docs/verification.md) times margin: no convergence to measure
REFERENCE_ACCURACY_RAD = 1e-9
ENERGY_MIN_J = 1.0  # the balance is checked relative to e_dc when it exceeds this
FACTORS = (1, 2, 5, 10)
# shipped scenarios verified over a shorter horizon than they run, and why
HORIZONS_S = {
    "paper_fd": (
        1.0,
        "chaotic: the ideal wrist spins up to 8000 rad/s and two correct models "
        "part after about 2 s (1e-6 rad at 2.5 s from rounding alone, "
        "docs/paper.md); verified over the first second",
    ),
}
_GRID_NS = 1_000  # times are matched to the microsecond (they are multiples of 0.1 ms)


def scenario_path(name: str | Path) -> Path:
    """A scenario by file or by the name of a shipped one."""
    from cosim.app.locations import resolve

    return resolve(str(name))


# ---- co-simulation runs ---------------------------------------------------------------------


@dataclass
class CosimRun:
    """A finished co-simulation: its steps (s) per unit, the mechanics' q samples and the
    master's summary. ``notes``: steps that could not be refined as asked."""

    factor: int
    steps: dict[str, float]
    notes: list[str]
    t: np.ndarray  # (N,) s
    q: np.ndarray  # (N, 6) rad
    mcap: Path
    wall_loop_s: float
    real_time_factor: float


def refined_steps(path: Path, factor: int) -> tuple[dict[str, float], list[str]]:
    """Every unit's step divided by ``factor``; the drives unit (drives.fmu) keeps whole PWM
    periods (its step >= 1/f_pwm: the drives are sampled at f_pwm, and a shorter step only
    holds their outputs between samples). Returns (steps, notes on clamped units)."""
    from master.scenario import load_scenario

    if factor < 1:
        raise ValueError(f"factor: expected >= 1, got {factor}")
    config = config_from_scenario(path)
    T_pwm = config.drives.T_pwm
    steps, notes = {}, []
    for name, unit in load_scenario(path).model.units.items():
        step = unit.step / factor
        if Path(unit.fmu).stem == "drives":  # sampled at f_pwm: whole periods refine it
            periods = max(1, round(step / T_pwm))
            if periods * T_pwm > step * (1 + 1e-9):
                notes.append(
                    f"{name}: step {step:.3g} s is below one PWM period; "
                    f"{periods * T_pwm:.3g} s used"
                )
            step = periods * T_pwm
        steps[name] = float(f"{step:.12g}")
    return steps, notes


class _NoViewer:
    """Recorder extra channels that record nothing (no /tf, /joint_states: not needed here)."""

    def on_start(self, sim, writer) -> None:
        pass

    def on_output(self, unit, t_ns, outputs) -> None:
        pass

    def on_batch(self, batch) -> list:
        return []  # no extra messages; lets the recorder take its batched path


def run_cosim(
    path: Path,
    factor: int,
    stop_time: float | None,
    workdir: Path,
    fmu_dirs: list[Path] | None = None,
) -> CosimRun:
    """Run the scenario through the master with its steps divided by ``factor``; FMUs from
    ``fmu_dirs`` (default: the project's fmus/)."""
    from cosim.app.locations import fmu_search
    from master.mcap_info import read_unit_channel
    from master.run import run_scenario

    steps, notes = refined_steps(path, factor)
    overrides = [f"{name}.step={step!r}" for name, step in steps.items()]
    mcap = workdir / f"{path.stem}_x{factor}.mcap"
    summary = run_scenario(
        path,
        mcap,
        overrides,
        stop_time=stop_time,
        fmu_search=list(fmu_dirs) if fmu_dirs else fmu_search(),
        progress=False,
        extra_channels=_NoViewer(),
    )
    t, fields = read_unit_channel(mcap, "/mechanics")
    return CosimRun(
        factor, steps, notes, t, fields["q"], mcap, summary.wall_loop_s, summary.real_time_factor
    )


def _ticks(t) -> np.ndarray:
    """Times (s) as integer microseconds, for matching samples of different runs."""
    return np.rint(np.asarray(t) * 1e9 / _GRID_NS).astype(np.int64)


def joint_error(ref: ReferenceResult, t, q) -> np.ndarray:
    """max |q - q_ref| (6,) rad over the instants both have (the reference's grid)."""
    common, i_ref, i_run = np.intersect1d(_ticks(ref.t), _ticks(t), return_indices=True)
    if len(common) < 2:
        raise ValueError("the co-simulation and the reference share fewer than 2 instants")
    return np.abs(np.asarray(q)[i_run] - ref.q[i_ref]).max(axis=0)


# ---- energy balance -------------------------------------------------------------------------


def _trapezoid(t, power) -> float:
    return float(np.sum(0.5 * np.diff(t) * (power[1:] + power[:-1])))


def energy_balance(mcap: Path, config) -> dict:
    """The DC-bus energy against its sinks and stores, from a run's recorded signals (J).

    ``e_dc`` (drives) against: the change of the links' kinetic and potential energy and of
    the rotors' kinetic energy (mechanics e_kin, e_pot, e_rotor; the elastic drivetrain's
    e_rotor, e_spring), the friction loss (trapezoidal integral of the drivetrain's
    p_friction over its samples), the copper loss (drives e_copper), and two terms the
    recordings hold only indirectly: the windings' magnetic energy 0.75 (L_d i_d^2 +
    L_q i_q^2) of the recorded currents (the first and last steps' means; it matters on short
    horizons: 8 % of e_dc after 0.05 s, 0.03 % after 2.5 s) and, for the elastic gear, the
    damper's loss d (omega_m/n - qd)^2 (trapezoidal, from the drivetrain's omega_m and the
    mechanics' qd). ``config`` (:class:`cosim.app.reference.ReferenceConfig`) gives L_d, L_q, n,
    d. Returns every term, the residual (e_dc minus all of them) and residual / e_dc.
    """
    from master.mcap_info import read_unit_channel

    drives = read_unit_channel(mcap, "/drives")[1]
    t_me, mechanics = read_unit_channel(mcap, "/mechanics")
    t_dt, drivetrain = read_unit_channel(mcap, "/drivetrain")

    def delta(signal):
        return float(signal[-1] - signal[0])

    terms = {
        "e_dc": delta(drives["e_dc"]),
        "delta_e_kin": delta(mechanics["e_kin"]),
        "delta_e_pot": delta(mechanics["e_pot"]),
        "delta_e_rotor": delta(mechanics["e_rotor"]) + delta(drivetrain["e_rotor"]),
        "delta_e_spring": delta(drivetrain["e_spring"]),
        "e_friction": _trapezoid(t_dt, drivetrain["p_friction"]),
        "e_copper": delta(drives["e_copper"]),
        "delta_e_magnetic": 0.0,
        "e_damper": 0.0,
        "minus_w_ext": -delta(mechanics["w_ext"]),  # the flange wrench's work is a source
    }
    if config.fidelity != "ideal":
        magnetic = 0.75 * (
            drives["i_d"] ** 2 @ config.drives.L_d + drives["i_q"] ** 2 @ config.drives.L_q
        )
        terms["delta_e_magnetic"] = delta(magnetic)
    if config.drivetrain.elastic:
        gear = config.drivetrain
        _, i_dt, i_me = np.intersect1d(_ticks(t_dt), _ticks(t_me), return_indices=True)
        twist = drivetrain["omega_m"][i_dt] / gear.n - mechanics["qd"][i_me]
        terms["e_damper"] = _trapezoid(t_dt[i_dt], (twist * twist) @ gear.d)
    residual = terms["e_dc"] - sum(v for k, v in terms.items() if k != "e_dc")
    return {
        "terms": terms,
        "residual_J": residual,
        "relative": residual / terms["e_dc"] if terms["e_dc"] else float("inf"),
    }


def reference_energy(ref: ReferenceResult) -> dict:
    """The reference's balance (J): the same terms from its exact quadratures, plus the
    magnetic energy of the windings and the gear damper's loss."""
    e = ref.energies

    def delta(k):
        return float(e[k][-1] - e[k][0])

    terms = {
        "e_dc": delta("e_dc"),
        "delta_e_kin": delta("e_kin"),
        "delta_e_pot": delta("e_pot"),
        "delta_e_rotor": delta("e_rotor"),
        "delta_e_spring": delta("e_spring"),
        "e_friction": delta("e_friction"),
        "e_copper": delta("e_copper"),
        "delta_e_magnetic": delta("e_magnetic"),
        "e_damper": delta("e_damper"),
        "minus_w_ext": -delta("e_ext"),
    }
    residual = float(ref.energy_residual()[-1])
    return {
        "terms": terms,
        "residual_J": residual,
        "relative": residual / terms["e_dc"] if terms["e_dc"] else float("inf"),
    }


# ---- the verification -----------------------------------------------------------------------


def verify_scenario(
    name: str | Path,
    stop_time: float | None = None,
    factors=FACTORS,
    workdir: Path | None = None,
    rtol: float = 1e-10,
    energy: bool = True,
    progress=None,
    fmu_dirs: list[Path] | None = None,
) -> dict:
    """Reference vs co-simulation at each step factor for one scenario (a JSON-able dict).

    Two references: the physics (the motor model sees the true rotor angle and speed), and
    the drives unit's own approximation (``held_speed``: in each PWM period the speed of its
    start, which no communication step changes). The error bound is checked against the
    physics; the convergence, which is about the coupling error, against ``held_speed``;
    their difference is reported as the drives' PWM-period floor.
    """
    path = scenario_path(name)
    factors = sorted({int(f) for f in factors} | {1})
    say = progress or (lambda message: None)
    with tempfile.TemporaryDirectory(prefix="cosim_verify_") as tmp:
        work = Path(workdir) if workdir else Path(tmp)
        work.mkdir(parents=True, exist_ok=True)
        horizon, why = HORIZONS_S.get(path.stem, (None, ""))
        if stop_time is None and horizon is not None:
            stop_time = horizon
            say(f"{path.stem}: over {horizon:g} s: {why}")
        else:
            why = ""
        config = config_from_scenario(path, stop_time=stop_time)
        refs, walls = {}, {}
        # the held speed changes only the motor's electrical model: ideal drives have none
        for held in (False, True) if config.fidelity != "ideal" else (False,):
            say(
                f"{config.name}: reference{' (held speed)' if held else ''} over "
                f"{config.stop_time:g} s ..."
            )
            start = time.perf_counter()
            refs[held] = simulate(config, rtol=rtol, held_speed=held)
            walls[held] = time.perf_counter() - start
        if config.fidelity == "ideal":
            refs[True], walls[True] = refs[False], walls[False]
        ref, ref_held = refs[False], refs[True]
        rows, runs = [], {}
        for factor in factors:
            say(f"{config.name}: co-simulation, steps / {factor} ...")
            run = run_cosim(path, factor, config.stop_time, work, fmu_dirs)
            runs[factor] = run
            err, err_held = joint_error(ref, run.t, run.q), joint_error(ref_held, run.t, run.q)
            rows.append(
                {
                    "factor": factor,
                    "steps_s": run.steps,
                    "notes": run.notes,
                    "max_err_per_joint_rad": err.tolist(),
                    "max_err_rad": float(err.max()),
                    "held_err_per_joint_rad": err_held.tolist(),
                    "held_err_rad": float(err_held.max()),
                    "wall_loop_s": run.wall_loop_s,
                    "real_time_factor": run.real_time_factor,
                }
            )
        for key in ("max_err_rad", "held_err_rad"):
            base = rows[0][key]
            for row in rows:
                row[key.replace("err_rad", "shrink")] = (
                    base / row[key] if row[key] > 0 else float("inf")
                )
        floor = np.abs(ref.q - ref_held.q).max(axis=0)
        result = {
            "scenario": config.name,
            "stop_time_s": config.stop_time,
            "horizon_reason": why,
            "reference": {**ref.stats, "wall_s": walls[False]},
            "reference_held_speed": {**ref_held.stats, "wall_s": walls[True]},
            "drives_floor_per_joint_rad": floor.tolist(),
            "rows": rows,
            "error_bound_rad": ERROR_BOUND_RAD,
            "min_shrink_10x": MIN_SHRINK,
        }
        result["error_ok"] = rows[0]["max_err_rad"] <= ERROR_BOUND_RAD
        ten = next((r for r in rows if r["factor"] == 10), None)
        result["shrink_10x"] = ten["held_shrink"] if ten else None
        result["shrink_10x_physics"] = ten["max_shrink"] if ten else None
        result["shrink_ok"] = None if ten is None else bool(ten["held_shrink"] >= MIN_SHRINK)
        result["at_reference_accuracy"] = rows[0]["held_err_rad"] <= REFERENCE_ACCURACY_RAD
        if ten is not None and not result["shrink_ok"] and result["at_reference_accuracy"]:
            result["shrink_ok"] = None  # no shrink to measure below the reference's own error
        if ten is not None and result["shrink_ok"] is False:
            variant = without_quantisation(path, work / f"{path.stem}_continuous.yaml")
            if variant is not None:
                say(f"{config.name}: convergence again without the encoders' quantisation ...")
                result["shrink_10x_continuous"] = verify_scenario(
                    variant, config.stop_time, (1, 10), work, rtol, energy=False, fmu_dirs=fmu_dirs
                )["shrink_10x"]
                result["shrink_ok"] = bool(result["shrink_10x_continuous"] >= MIN_SHRINK)
        result["reference_energy"] = reference_energy(ref)
        if energy:
            balance = energy_balance(runs[1].mcap, config)
            balance["ok"] = abs(balance["relative"]) <= ENERGY_BOUND
            # a scenario that draws (almost) nothing from the bus has no ratio to check
            balance["checked"] = abs(balance["terms"]["e_dc"]) > ENERGY_MIN_J
            result["energy"] = balance
    return result


def without_quantisation(path: Path, out: Path) -> Path | None:
    """A copy of scenario ``path`` at ``out`` whose controller measures the angles without
    quantisation (``encoder_bits: 0``), or None when it does already (or has no controller).
    A quantiser is a discontinuity: where a joint sits near a count's edge, a 1e-9 rad
    difference flips the count, and the controller feeds that count back with its gain, so
    with quantisation the coupling error stops shrinking at a floor that no step size removes
    (twin_circle's sticking wrist: 2e-6 rad at every step); the convergence of the coupling
    itself is measured on the system without it. (The drives' encoder stays: their field
    orientation needs one.)"""
    from ruamel.yaml import YAML

    from cosim.app.reference_config import _tables

    start = next(v.start for v in _tables()["controller"].variables if v.name == "encoder_bits")
    yaml = YAML()
    scenario = yaml.load(Path(path).read_text())
    quantising = False
    for unit in scenario["units"].values():
        if Path(unit["fmu"]).stem != "controller":
            continue
        parameters = unit.setdefault("parameters", {})
        quantising |= int(parameters.get("encoder_bits", start)) > 0
        parameters["encoder_bits"] = 0
    if not quantising:
        return None
    with open(out, "w") as f:
        yaml.dump(scenario, f)
    return out


def shipped_scenarios() -> tuple[list[Path], list[tuple[str, str]]]:
    """The shipped scenarios the reference can model, and (name, why not) for the others."""
    from cosim.app.locations import SCENARIO_DIR, shipped

    modelled, skipped = [], []
    for name, path in sorted(shipped(SCENARIO_DIR).items()):
        try:
            config_from_scenario(path)
        except ValueError as exc:  # ScenarioError is one too
            skipped.append((name, str(exc).replace(str(path), name)))
            continue
        modelled.append(path)
    return modelled, skipped


def verify(
    scenarios=SCENARIOS,
    stop_time: float | None = None,
    factors=FACTORS,
    json_path: Path | None = None,
    workdir: Path | None = None,
    rtol: float = 1e-10,
    progress=None,
    skipped=(),
) -> dict:
    """Every scenario's verification; the energy balance is checked on every scenario with a
    DC-bus energy. ``skipped``: (name, reason) of scenarios the reference cannot model, for the
    report. Writes ``json_path`` when given."""
    from cosim.app.paper import machine_info

    results = {
        "machine": machine_info(),
        "scenarios": [],
        "skipped": [{"scenario": n, "reason": why} for n, why in skipped],
    }
    for name in scenarios:
        results["scenarios"].append(
            verify_scenario(name, stop_time, factors, workdir, rtol, progress=progress)
        )
    checks = []
    for r in results["scenarios"]:
        checks += [r["error_ok"]] + ([] if r["shrink_ok"] is None else [r["shrink_ok"]])
        if r.get("energy", {}).get("checked"):
            checks.append(r["energy"]["ok"])
    results["passed"] = bool(all(checks))
    if json_path:
        Path(json_path).parent.mkdir(parents=True, exist_ok=True)
        write_text(json_path, json.dumps(results, indent=2))
    return results


# ---- printing ----------------------------------------------------------------------------------


def _mark(ok: bool) -> str:
    return "ok" if ok else "FAILED"


def print_report(results: dict, console) -> None:
    from rich.table import Table

    units = ("controller", "drives", "drivetrain", "mechanics")
    for r in results["scenarios"]:
        ref = r["reference"]
        console.print(
            f"[bold]{r['scenario']}[/bold]: {r['stop_time_s']:g} s; reference: Radau "
            f"rtol {ref['rtol']:g}, {ref['periods']} PWM periods, {ref['steps']} "
            f"steps, {ref['wall_s']:.0f} s (held speed: "
            f"{r['reference_held_speed']['wall_s']:.0f} s)"
        )
        if r.get("horizon_reason"):
            console.print(f"  over {r['stop_time_s']:g} s only: {r['horizon_reason']}")
        table = Table(
            title=f"{r['scenario']}: max |q_cosim - q_ref| per joint [rad] with every "
            "co-simulation step / factor; upper line against the physics "
            "reference, lower (held) against the reference with the drives' "
            "held speed per PWM period (the coupling error alone); floor: "
            "physics - held, the drives' approximation"
        )
        for col in ("steps /", "ref", *units, "joint 1", "2", "3", "4", "5", "6", "max", "shrink"):
            table.add_column(col, justify="right")
        for row in r["rows"]:
            steps = row["steps_s"]
            step_cells = [f"{steps[u]:.3g}" if u in steps else "-" for u in units]
            table.add_row(
                str(row["factor"]),
                "physics",
                *step_cells,
                *(f"{e:.2e}" for e in row["max_err_per_joint_rad"]),
                f"{row['max_err_rad']:.2e}",
                f"{row['max_shrink']:.1f}x",
            )
            table.add_row(
                "",
                "held",
                *([""] * len(units)),
                *(f"{e:.2e}" for e in row["held_err_per_joint_rad"]),
                f"{row['held_err_rad']:.2e}",
                f"{row['held_shrink']:.1f}x",
            )
        table.add_row(
            "",
            "floor",
            *([""] * len(units)),
            *(f"{e:.2e}" for e in r["drives_floor_per_joint_rad"]),
            f"{max(r['drives_floor_per_joint_rad']):.2e}",
            "",
        )
        console.print(table)
        for row in r["rows"]:
            for note in row["notes"]:
                console.print(f"  steps / {row['factor']}: {note}")
        if (
            r.get("at_reference_accuracy")
            and r["shrink_10x"] is not None
            and r["shrink_ok"] is None
        ):
            shrink = (
                f"10x smaller steps: not checked, the error is at the reference's own "
                f"accuracy (<= {REFERENCE_ACCURACY_RAD:g} rad)"
            )
        elif r["shrink_ok"] is None:
            shrink = "10x smaller steps: not run (no factor 10)"
        else:
            shrink = (
                f"10x smaller steps: coupling error {r['shrink_10x']:.1f}x smaller >= "
                f"{r['min_shrink_10x']:g}x: {_mark(r['shrink_ok'])} (against the physics: "
                f"{r['shrink_10x_physics']:.1f}x)"
            )
        if r.get("shrink_10x_continuous") is not None:
            shrink = (
                f"10x smaller steps: coupling error {r['shrink_10x']:.1f}x smaller: at the "
                f"encoders' quantisation floor; without quantisation "
                f"{r['shrink_10x_continuous']:.1f}x >= {r['min_shrink_10x']:g}x: "
                f"{_mark(r['shrink_ok'])}"
            )
        console.print(
            f"  default rates: max error {r['rows'][0]['max_err_rad']:.2e} rad <= "
            f"{r['error_bound_rad']:g}: {_mark(r['error_ok'])}; {shrink}"
        )
        if "energy" in r:
            _print_energy(console, r)
    if results.get("skipped"):
        table = Table(title="shipped scenarios the reference cannot model (not verified)")
        table.add_column("scenario")
        table.add_column("why")
        for row in results["skipped"]:
            table.add_row(row["scenario"], row["reason"])
        console.print(table)
    console.print(
        f"[bold]verify: {'passed' if results['passed'] else 'FAILED'}[/bold] "
        f"(machine: {results['machine']['cpu']}, {results['machine']['cores']} cores)"
    )


def _print_energy(console, r: dict) -> None:
    from rich.table import Table

    co, ref = r["energy"], r["reference_energy"]
    table = Table(
        title=f"{r['scenario']}: energy balance over {r['stop_time_s']:g} s [J] "
        "(co-simulation at default rates, from its recorded signals)"
    )
    for col in ("term", "co-simulation", "reference"):
        table.add_column(col, justify="right")
    for key, value in co["terms"].items():
        table.add_row(key, f"{value:.6g}", f"{ref['terms'][key]:.6g}")
    table.add_row("residual", f"{co['residual_J']:.3g}", f"{ref['residual_J']:.3g}")
    table.add_row("residual / e_dc", f"{co['relative']:.3%}", f"{ref['relative']:.1e}")
    console.print(table)
    verdict = _mark(co["ok"])
    if not co.get("checked", True):
        verdict += f" (not checked: e_dc below {ENERGY_MIN_J:g} J)"
    console.print(f"  energy balance within {ENERGY_BOUND:.0%} of the DC energy: {verdict}")


def run_verify(
    scenarios=None,
    stop_time=None,
    factors=FACTORS,
    json_path="runs/verify.json",
    workdir=None,
    rtol: float = 1e-10,
    all_shipped: bool = False,
) -> int:
    import sys

    from rich.console import Console

    from cosim.app.locations import build_stale_fmus

    build_stale_fmus()
    console = Console(width=150)
    skipped = []
    if all_shipped:
        modelled, skipped = shipped_scenarios()
        scenarios = [*(scenarios or []), *modelled]
    results = verify(
        scenarios or SCENARIOS,
        stop_time,
        factors,
        json_path,
        workdir,
        rtol,
        progress=lambda m: print(m, file=sys.stderr, flush=True),
        skipped=skipped,
    )
    print_report(results, console)
    if json_path:
        console.print(f"results: {json_path}")
    return 0 if results["passed"] else 1


# ---- the coupling without the friction law ---------------------------------------------------

FRICTION_LAW_PREFIX = "friction_"  # the variables that hand the mechanics the friction law


def without_friction_law(path: Path, out: Path) -> Path:
    """A copy of scenario ``path`` at ``out`` as a master that ignores the friction-law
    variables runs it: ``auto_connect: false`` and every connection the master would make by
    name, except ``friction_*`` (so the mechanics integrates the drivetrain's linearisation
    alone, the coupling before the law was handed over; the mechanics' friction-law inputs
    keep their start values, 0). Returns ``out``."""
    from ruamel.yaml import YAML

    from cosim.app.reference_config import _tables

    yaml = YAML()
    scenario = yaml.load(Path(path).read_text())
    units = {name: _tables()[Path(unit["fmu"]).stem] for name, unit in scenario["units"].items()}

    def names(table, causality):
        return {v.name.split("[")[0] for v in table.variables if v.causality == causality}

    connections = list(scenario.get("connections", []))
    taken = {c.split("->")[1].strip() for c in connections}
    for unit, table in units.items():
        for name in sorted(names(table, "input")):
            sources = [u for u, t in units.items() if u != unit and name in names(t, "output")]
            if (
                f"{unit}.{name}" in taken
                or len(sources) != 1
                or name.startswith(FRICTION_LAW_PREFIX)
            ):
                continue
            connections.append(f"{sources[0]}.{name} -> {unit}.{name}")
        law = sorted(n for n in names(table, "input") if n.startswith(FRICTION_LAW_PREFIX))
        if law:  # left at their start values (0: no law), as such a master leaves them
            inputs = scenario["units"][unit].setdefault("inputs", {})
            for name in law:
                inputs[name] = 0.0
    scenario["auto_connect"] = False
    scenario["connections"] = connections
    with open(out, "w") as f:
        yaml.dump(scenario, f)
    return out
