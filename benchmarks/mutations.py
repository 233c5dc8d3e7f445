"""Mutation check of the test suite: does a test fail when the physics, the units' C code, the
master or the recorder is broken on purpose? (Not run by CI; it takes several minutes.)

Each mutation below names a file, an exact text in it, its replacement and the tests that
should catch it. The repository's files (``git ls-files``, with new files not yet committed)
are copied once into a temporary folder; for each mutation the text is replaced there, the
named tests run with this interpreter (``PYTHONPATH`` and the working folder set to the copy,
so the FMUs the tests build come from the mutated sources), and the file is restored. A
mutation is *killed* when a test fails, *survived* otherwise. The named tests are first run
on the unmutated copy: they must pass, or a kill would mean nothing.

    python benchmarks/mutations.py                  # every mutation
    python benchmarks/mutations.py stribeck_c ...   # only these (by name)
    python benchmarks/mutations.py --list

Exit 0 when every mutation is killed, 1 otherwise, 2 (before anything runs, and also with
``--list``, which the suite runs) when any mutation's ``old`` text does not occur exactly once
in its file.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

from machine import run_main  # benchmarks/machine.py, beside this file

ROOT = Path(__file__).resolve().parents[1]
TIMEOUT_S = 900


@dataclass(frozen=True)
class Mutation:
    name: str
    file: str
    old: str
    new: str
    tests: tuple[str, ...]


def _t(path: str, *names: str) -> tuple[str, ...]:
    return tuple(f"tests/{path}::{name}" for name in names)


MUTATIONS = (
    # ---- the master ---------------------------------------------------------------------------
    Mutation(
        "event_one_step_late",
        "master/system.py",
        "            out.append((t_ns, unit, var, value))\n",
        "            out.append((t_ns + steps[unit], unit, var, value))\n",
        _t("test_schedule_exact.py", "test_an_event_acts_on_the_step_that_starts_at_its_time"),
    ),
    Mutation(
        "feedthrough_refresh_off",
        "master/schedule.py",
        "                if other != name\n                and other in refreshable\n",
        "                if False\n                and other in refreshable\n",
        _t(
            "test_schedule_exact.py",
            "test_the_rigid_motor_side_is_n_times_the_link_side_on_every_step",
        ),
    ),
    Mutation(
        "unit_order_reversed",
        "master/system.py",
        "            remaining.remove(pick)\n        return order\n",
        "            remaining.remove(pick)\n        return order[::-1]\n",
        _t("test_schedule_exact.py", "test_the_gauss_seidel_order_follows_the_signal_flow"),
    ),
    Mutation(
        "python_loop_stamps_step_start",
        "master/schedule.py",
        "stepped.append((name, unit, t_ns + h_ns))",
        "stepped.append((name, unit, t_ns))",
        _t("test_master_robot.py", "test_native_loop_records_what_the_python_loop_records"),
    ),
    Mutation(
        "unit_mismatch_unchecked",
        "master/system.py",
        "            if s_unit != d_unit:\n",
        "            if False:\n",
        _t("test_master.py", "test_each_validation_problem_names_file_line_key"),
    ),
    # ---- any FMI 2.0 unit (tests/test_any_fmu.py: hand-written C FMUs against fmpy) -----------
    Mutation(
        "any_types_connect",
        "master/fmi_types.py",
        "    if src == dst:\n        return True\n    pair = {src_type, dst_type}\n",
        "    if True:\n        return True\n    pair = {src_type, dst_type}\n",
        _t("test_any_fmu.py", "test_typed_connections_fit_or_are_errors_naming_both_ends"),
    ),
    Mutation(
        "start_values_ignored",
        "master/schedule.py",
        "value = sys.input_values[name].get(var, start_value(desc.variables[var]))",
        "value = sys.input_values[name].get(var)",
        _t(
            "test_any_fmu.py",
            "test_boolean_string_enumeration_inputs_keep_start_values_take_values_and_events",
        ),
    ),
    Mutation(
        "fixed_step_unchecked",
        "master/system.py",
        "not desc.variable_step\n                and desc.default_step",
        "False\n                and desc.default_step",
        _t("test_any_fmu.py", "test_a_declared_fixed_step_must_be_the_step"),
    ),
    Mutation(
        "second_instance_allowed",
        "master/system.py",
        "if desc.only_once and key in first_of:",
        "if False:",
        _t(
            "test_any_fmu.py", "test_an_fmu_instantiable_once_per_process_refuses_a_second_instance"
        ),
    ),
    Mutation(
        "no_dependencies_read_as_none",
        "master/fmu.py",
        "{v.name for v in inputs}\n                if deps is None",
        "set()\n                if deps is None",
        _t("test_any_fmu.py", "test_typed_connections_fit_or_are_errors_naming_both_ends"),
    ),
    Mutation(
        "fmu_log_not_stored",
        "master/recorder.py",
        '        self._write_logs()\n        for name, notes in getattr(sim, "notes", {}).items():',
        '        for name, notes in getattr(sim, "notes", {}).items():',
        _t("test_any_fmu.py", "test_log_categories_are_shown_and_stored"),
    ),
    Mutation(
        "integers_recorded_as_int64",
        "master/cdr_layout.py",
        '    "int32": (4, "<i4"),\n',
        '    "int32": (4, "<i8"),\n',
        _t(
            "test_any_fmu.py",
            "test_integer_and_boolean_outputs_equal_fmpy_with_parameters_from_yaml_and_set",
        ),
    ),
    Mutation(
        "arm_base_not_turned",
        "master/viewer.py",
        "    half = 0.5 * viewer.base_yaw",
        "    half = 0.0",
        _t("test_two_arms.py", "test_both_robots_are_in_the_viewer"),
    ),
    Mutation(
        "negative_times_accepted",
        "master/scenario.py",
        "    if ns < smallest_ns:\n",
        "    if False:\n",
        _t("test_master_robot.py", "test_cli_exit_codes"),
    ),
    Mutation(
        "summary_max_without_abs",
        "master/run.py",
        "largest = np.abs(batch.snapshots[:, batch.slices[unit].start + index][rows])",
        "largest = batch.snapshots[:, batch.slices[unit].start + index][rows]",
        _t("test_master_robot.py", "test_cli_exit_codes"),
    ),
    Mutation(
        "inspect_drops_units",
        "master/cli.py",
        'v.type,\n            v.unit or "",',
        'v.type,\n            "",',
        _t("test_master_robot.py", "test_cli_exit_codes"),
    ),
    # ---- the recorder -------------------------------------------------------------------------
    Mutation(
        "decimation_keeps_wrong_rows",
        "master/recorder.py",
        "rows = rows[(count + np.arange(len(rows))) % every == 0]",
        "rows = rows[(count + np.arange(len(rows))) % every == 1]",
        _t("test_master.py", "test_decimation"),
    ),
    Mutation(
        "publish_time_zero",
        "master/mcap_writer.py",
        "publish = t_ns if publish_time is None else publish_time",
        "publish = 0 if publish_time is None else publish_time",
        _t(
            "test_recorder.py",
            "test_messages_with_their_own_publish_times_and_sequences_as_mcap_writes_them",
            "test_cdr_records_are_the_single_message_records",
        ),
    ),
    Mutation(
        "sequence_numbers_from_zero",
        "master/mcap_writer.py",
        "sequence[mine] = np.arange(first + 1, first + count + 1)",
        "sequence[mine] = np.arange(first, first + count)",
        _t("test_rosbag.py", "test_sequence_numbers_count_per_channel"),
    ),
    Mutation(
        "tf_parent_and_child_swapped",
        "master/viewer_messages.py",
        "        cdr.string(parent)\n        cdr.string(child)\n",
        "        cdr.string(child)\n        cdr.string(parent)\n",
        _t("test_viewer.py", "test_tf_message_encoder_writes_what_the_ros2_library_writes"),
    ),
    Mutation(
        "recover_profile_dropped",
        "master/recover.py",
        "    writer.start(profile=profile,",
        '    writer.start(profile="",',
        _t("test_misuse.py", "test_a_recovered_recording_exports_as_a_bag_that_rosbags_reads"),
    ),
    # ---- the compiled stepping loop (master/_stepper.c): Integer and Boolean inputs ----------
    Mutation(
        "stepper_integer_inputs_not_set",
        "master/_stepper.c",
        "    if (u->in_int.n && (status = set_ints(&u->in_int, u->component, u->inputs, 0)) > 1)",
        "    if (0 && (status = set_ints(&u->in_int, u->component, u->inputs, 0)) > 1)",
        _t(
            "test_any_fmu.py",
            "test_a_receiving_unit_shows_the_integers_and_booleans_it_was_given[native]",
        ),
    ),
    Mutation(
        "stepper_integer_inputs_as_booleans",
        "master/_stepper.c",
        "set_ints(&u->in_int, u->component, u->inputs, 0)",
        "set_ints(&u->in_int, u->component, u->inputs, 1)",
        _t(
            "test_any_fmu.py",
            "test_a_receiving_unit_shows_the_integers_and_booleans_it_was_given[native]",
        ),
    ),
    Mutation(
        "stepper_integers_through_a_float",
        "master/_stepper.c",
        ": (int)buffer[part->at + k];",
        ": (int)(float)buffer[part->at + k];",
        _t(
            "test_any_fmu.py",
            "test_a_receiving_unit_shows_the_integers_and_booleans_it_was_given[native]",
        ),
    ),
    Mutation(
        "stepper_boolean_inputs_not_set",
        "master/_stepper.c",
        "    if (u->in_bool.n && (status = set_ints(&u->in_bool, u->component, u->inputs, 1)) > 1)",
        "    if (0 && (status = set_ints(&u->in_bool, u->component, u->inputs, 1)) > 1)",
        _t(
            "test_any_fmu.py",
            "test_a_receiving_unit_shows_the_integers_and_booleans_it_was_given[native]",
        ),
    ),
    # ---- pacing, live serving, steering --------------------------------------------------------
    Mutation(
        "pacer_never_sleeps",
        "master/pacing.py",
        "            self.sleep(ahead)\n",
        "            pass\n",
        _t("test_realtime.py", "test_a_machine_that_keeps_up_sleeps_and_is_never_late"),
    ),
    Mutation(
        "lateness_of_the_window_end_only",
        "master/pacing.py",
        "late = np.maximum(now - (self.origin + times / NS / self.speed), 0.0)",
        "late = np.maximum(now - (self.origin + times[-1:].repeat(len(times)) / NS "
        "/ self.speed), 0.0)",
        _t("test_realtime.py", "test_lateness_of_every_sample_against_its_deadline"),
    ),
    Mutation(
        "replay_one_step_late",
        "master/steering.py",
        "for when, unit, var, value in self.events if when == t_ns]",
        "for when, unit, var, value in self.events if when == t_ns + 1_000_000]",
        _t("test_live.py", "test_events_from_repeats_the_live_run_to_the_last_bit"),
    ),
    Mutation(
        "replay_ignores_the_log_epoch",
        "master/steering.py",
        '                epoch = int(channel.metadata.get("log_epoch_ns", 0))\n',
        "                epoch = 0\n",
        _t(
            "test_rosbag.py",
            "test_events_from_a_log_epoch_recording_act_at_their_simulated_times",
        ),
    ),
    # ---- the physics (Python) -----------------------------------------------------------------
    Mutation(
        "stribeck_exponent_python",
        "cosim/friction.py",
        "np.exp(-(x**2))",
        "np.exp(-x)",
        _t("test_closed_forms.py", "test_the_python_stribeck_law_has_the_closed_form"),
    ),
    Mutation(
        "armature_ignored",
        "fmu_sources/mechanics/mechanics_fmi.cpp",
        "mechanics::arm_create(c->reals, c->booleans[VR_armature] != 0)",
        "mechanics::arm_create(c->reals, false)",
        _t("test_closed_forms.py", "test_the_armature_adds_the_reflected_rotor_inertia"),
    ),
    Mutation(
        "pmsm_reluctance_torque_sign",
        "cosim/pmsm.py",
        "saliency = (params.L_d - params.L_q)[axis]",
        "saliency = (params.L_q - params.L_d)[axis]",
        _t("test_pmsm.py", "test_averaged_period_matches_rk4_of_the_dq_ode"),
    ),
    Mutation(
        "pmsm_encoder_rounds",
        "cosim/pmsm.py",
        "return np.floor(turn * counts) / counts * 2.0 * np.pi",
        "return np.round(turn * counts) / counts * 2.0 * np.pi",
        _t("test_pmsm.py", "test_encoder_reads_whole_counts"),
    ),
    Mutation(
        "kinematics_dh_twist_sign",
        "cosim/kinematics.py",
        "T[:, 1, 0], T[:, 1, 1], T[:, 1, 2], T[:, 1, 3] = st * ca, ct * ca, -sa, y_d",
        "T[:, 1, 0], T[:, 1, 1], T[:, 1, 2], T[:, 1, 3] = st * ca, ct * ca, sa, y_d",
        _t("test_kinematics.py", "test_fk_and_frames_match_pinocchio"),
    ),
    Mutation(
        "newton_euler_gyroscopic_term_dropped",
        "cosim/dynamics/newton_euler.py",
        "out[13:16] = np.cross(w, inertia @ w) + mass * np.cross(com, w_w_c)",
        "out[13:16] = mass * np.cross(com, w_w_c)",
        _t(
            "test_dynamics.py",
            "test_Mdot_minus_2S_is_skew_symmetric",
            "test_three_methods_agree_on_1000_random_states",
        ),
    ),
    Mutation(
        "eq23_velocity_not_divided_by_T",
        "cosim/trajectory.py",
        "(1.0 - math.cos(angle)) / T,",
        "(1.0 - math.cos(angle)),",
        ("tests/test_trajectory.py",),
    ),
    Mutation(
        "gear_friction_sign",
        "cosim/drivetrain.py",
        "tau_j = joint_torque_from_motor(self.n, tau_m, self.eta, omega_m) - tau_f",
        "tau_j = joint_torque_from_motor(self.n, tau_m, self.eta, omega_m) + tau_f",
        _t("test_master_robot.py", "test_swap_a_unit_by_one_line"),
    ),
    # ---- the units' C and C++ code ------------------------------------------------------------
    Mutation(
        "stribeck_exponent_c",
        "fmu_sources/drivetrain/drivetrain_core.c",
        "exp(-(x * x))",
        "exp(-x)",
        _t("test_closed_forms.py", "test_the_rigid_drivetrain_has_the_stribeck_closed_form"),
    ),
    Mutation(
        "stribeck_viscous_sign_c",
        "fmu_sources/drivetrain/drivetrain_core.c",
        "+ f->f_v * qd; /* Eq. 25 */",
        "- f->f_v * qd; /* Eq. 25 */",
        _t("test_closed_forms.py", "test_the_rigid_drivetrain_has_the_stribeck_closed_form"),
    ),
    Mutation(
        "drives_copper_loss_without_factor",
        "fmu_sources/drives/pmsm_core.c",
        "s_pcu += w * (1.5 * ax->R",
        "s_pcu += w * (ax->R",
        _t("test_drives_fmu.py", "test_energy_balance_over_100_ms"),
    ),
    Mutation(
        "drives_delay_compensation_half",
        "fmu_sources/drives/pmsm_core.c",
        "theta_hat + 1.5 * omega_e * T",
        "theta_hat + 0.5 * omega_e * T",
        _t("test_drives_fmu.py", "test_matches_reference_period_by_period_and_per_step"),
    ),
    Mutation(
        "drives_shaft_still_within_a_step",
        "fmu_sources/drives/drives.c",
        "theta_m + omega_m * ((sp->phase + (double)j) * T), omega_m,",
        "theta_m, omega_m,",
        _t("test_drives_fmu.py", "test_matches_reference_period_by_period_and_per_step"),
    ),
    Mutation(
        "drives_torque_summed_not_averaged",
        "fmu_sources/drives/drives.c",
        "    sum->tau_m /= n;\n",
        "",
        _t("test_drives_fmu.py", "test_matches_reference_period_by_period_and_per_step"),
    ),
    Mutation(
        "drives_carried_period_at_the_steps_start",
        "fmu_sources/drives/drives.c",
        "carry_period(c, phase + (double)sp.n_new);",
        "carry_period(c, (double)sp.n_new);",
        _t("test_drives_fmu.py", "test_steps_of_any_size_follow_the_pwm_clock"),
    ),
    Mutation(
        "ideal_drives_energy_off_by_rounding",
        "fmu_sources/ideal_drives/ideal_drives.c",
        "    d->energy += p_dc * h;",
        "    d->energy += p_dc * h * (1 + 1e-15);",
        _t("test_ideal_drives_fmu.py", "test_same_bits_as_the_python_reference"),
    ),
    Mutation(
        "playback_hold_without_tolerance",
        "fmu_sources/playback/playback.c",
        "    const double key = t + TIME_TOLERANCE;",
        "    const double key = t;",
        _t("test_playback_fmu.py", "test_same_numbers_as_the_reference"),
    ),
    Mutation(
        "playback_hex_numbers",
        "fmu_sources/playback/playback.c",
        "    if (i < n && s[i] == '.') {",
        "    if (i < n && (s[i] == '.' || s[i] == 'x')) {",
        _t("test_playback_fmu.py", "test_every_check_as_the_reference"),
    ),
    # ---- the controller (native C++) against its Python reference ---------------------------
    Mutation(
        "pd_gravity_at_the_reference",
        "fmu_sources/controller/laws.cpp",
        "pinocchio::computeGeneralizedGravity(m.model, m.data, m.q);",
        "pinocchio::computeGeneralizedGravity(m.model, m.data, m.q_d);",
        _t("test_controller_fmu.py", "test_every_law_equals_the_reference[6-pd_gravity-none]"),
    ),
    Mutation(
        "ctc_friction_at_the_reference_speed",
        "fmu_sources/controller/laws.cpp",
        "if (s.friction_ff == FF_MEASURED)\n            add_friction(s, m.qd, tau);",
        "if (s.friction_ff == FF_MEASURED)\n            add_friction(s, m.qd_d, tau);",
        _t(
            "test_controller_fmu.py",
            "test_computed_torque_friction_and_encoder[20-coulomb_viscous]",
        ),
    ),
    Mutation(
        "encoder_rounds_down",
        "fmu_sources/controller/controller.cpp",
        "std::nearbyint(s.n[i] * q_meas / s.resolution)",
        "std::floor(s.n[i] * q_meas / s.resolution)",
        _t("test_controller_fmu.py", "test_computed_torque_friction_and_encoder[20-none]"),
    ),
    Mutation(
        "speed_differenced_from_the_start",
        "fmu_sources/controller/controller.cpp",
        "        d.q_prev[i] = q[i];\n        qd[i] =",
        "        qd[i] =",
        _t("test_controller_fmu.py", "test_computed_torque_friction_and_encoder[20-none]"),
    ),
    Mutation(
        "payload_left_out_of_the_model",
        "fmu_sources/native/robot_model.hpp",
        "if (i == N - 1 && r[o.payload_mass] > 0.0) {",
        "if (false && r[o.payload_mass] > 0.0) {",
        _t(
            "test_controller_fmu.py",
            "test_a_point_mass_payload_is_a_payload",
            "test_a_scenario_robot_file_is_the_controllers_model",
        ),
    ),
    Mutation(
        "point_mass_payload_refused",
        "fmu_sources/native/robot_model.hpp",
        'if (may_be_empty && I.isZero(0.0)) return mass >= 0.0 ? "" : "mass must be >= 0 kg";',
        'if (may_be_empty && I.isZero(0.0) && mass == 0.0) return "";',
        _t("test_controller_fmu.py", "test_a_point_mass_payload_is_a_payload"),
    ),
    Mutation(
        "circle_branch_not_fixed",
        "fmu_sources/controller/circle.cpp",
        "if (s.ik_branch != IK_NEAREST && branch[k] != s.ik_branch) continue;",
        "if (false) continue;",
        _t("test_controller_fmu.py", "test_references[circle-front,up,flip]"),
    ),
    Mutation(
        "circle_without_the_classical_acceleration",
        "fmu_sources/controller/circle.cpp",
        "lu.solve(accel - bias)",
        "lu.solve(accel)",
        _t("test_controller_fmu.py", "test_references[circle-nearest]"),
    ),
    Mutation(
        "circle_reason_reworded",
        "fmu_sources/controller/circle.cpp",
        "all %d solutions violate the joint limits (",
        "all %d solutions break the limits (",
        _t(
            "test_controller_fmu.py",
            "test_circle_leaving_the_reach_fails_the_step_naming_the_time[limits]",
        ),
    ),
    Mutation(
        "fourier_offset_dropped",
        "fmu_sources/controller/references.cpp",
        "f.q_offset[i] = q_start[i] + sum;",
        "f.q_offset[i] = q_start[i];",
        _t("test_controller_fmu.py", "test_references[fourier]"),
    ),
    Mutation(
        "samples_a_tenth_of_a_sample_early",
        "fmu_sources/controller/controller.cpp",
        "const double end = t + h, tolerance = 1e-9 * Ts;",
        "const double end = t + h, tolerance = 0.1 * Ts;",
        _t("test_controller_fmu.py", "test_the_sample_timing_follows_the_reference"),
    ),
    Mutation(
        "state_lost_at_set_fmu_state",
        "fmu_sources/controller/controller.cpp",
        "        c->object = m;\n        return 1;",
        "        c->object = m;\n        if (c->core->progress.state != ST_INIT_MODE) "
        "std::memset(c->data, 0, sizeof(Data));\n        return 1;",
        _t("test_controller_fmu.py", "test_fmu_state_holds_the_controllers_state"),
    ),
    Mutation(
        "failed_step_not_undone",
        "fmu_sources/controller/controller.cpp",
        "            d = start;\n            std::memcpy(c->reals + VR_tau_m_ref_1, outputs, "
        "sizeof outputs);\n",
        "",
        _t(
            "test_controller_fmu.py",
            "test_circle_leaving_the_reach_fails_the_step_naming_the_time[limits]",
        ),
    ),
    Mutation(
        "samples_per_step_not_capped",
        "fmu_sources/controller/controller.cpp",
        "constexpr double MAX_SAMPLES_PER_STEP = 1e6;",
        "constexpr double MAX_SAMPLES_PER_STEP = 1e7;",
        _t("test_controller_fmu.py", "test_a_step_over_too_many_samples_is_discarded"),
    ),
    Mutation(
        "negative_gains_allowed",
        "fmu_sources/controller/variables.yaml",
        "min: 0.0\n    max: 1.0e7",
        "min: -1.0e7\n    max: 1.0e7",
        _t("test_controller_fmu.py", "test_values_outside_the_table_ranges_are_refused"),
    ),
    Mutation(
        "ik_arm_offset_sign",
        "cosim/native/kinematics.c",
        "g->y_d[i] = -g->sin_alpha[i] * d[i];",
        "g->y_d[i] = g->sin_alpha[i] * d[i];",
        _t("test_compiled.py", "test_the_arm_made_in_c_is_the_one_python_hands_over"),
    ),
    Mutation(
        "mechanics_rotor_energy_doubled",
        "fmu_sources/mechanics/mechanics.cpp",
        "const double e_rotor = 0.5 * arm_armature(*arm).dot(qd.cwiseProduct(qd));",
        "const double e_rotor = arm_armature(*arm).dot(qd.cwiseProduct(qd));",
        ("tests/test_mechanics_kernel.py",),
    ),
    # ---- the application ----------------------------------------------------------------------
    Mutation(
        "plot_error_sign",
        "cosim/app/plots.py",
        'ax.plot(controller.t, err[:, j], color=f"C{j}"',
        'ax.plot(controller.t, -err[:, j], color=f"C{j}"',
        _t("test_replay.py", "test_plot_writes_the_papers_figure_and_the_drive_signals"),
    ),
    Mutation(
        "stale_check_inverted",
        "fmu_sources/build.py",
        "return any(p.stat().st_mtime > built for p in source_files())",
        "return any(p.stat().st_mtime < built for p in source_files())",
        _t("test_commands.py", "test_a_run_rebuilds_the_stale_fmus_first"),
    ),
    Mutation(
        "verify_steps_not_refined",
        "cosim/app/verify.py",
        "        step = unit.step / factor\n",
        "        step = unit.step\n",
        _t("test_commands.py", "test_verify_writes_the_error_bound_and_a_shrinking_coupling_error"),
    ),
    Mutation(
        "bench_ratio_inverted",
        "cosim/app/bench.py",
        '"ratio": median / row["paper_s"]',
        '"ratio": row["paper_s"] / median',
        _t("test_commands.py", "test_bench_quick_times_are_finite_and_positive"),
    ),
    # ---- SSP out and in, a user's own unit ----------------------------------------------------
    Mutation(
        "ssp_real_values_rounded",
        "master/ssp_export.py",
        'ET.SubElement(element, q(NS_SSV, type_), {"value": _text(value)})',
        'ET.SubElement(element, q(NS_SSV, type_), {"value": ("%.4g" % value) if type_ == '
        '"Real" else _text(value)})',
        _t(
            "test_ssp.py",
            "test_exported_ssp_validates_and_runs_back_to_the_same_messages[paper_id]",
        ),
    ),
    Mutation(
        "ssp_one_connection_lost",
        "master/ssp_export.py",
        "        for link in system.links:\n",
        "        for link in system.links[1:]:\n",
        _t(
            "test_ssp.py",
            "test_exported_ssp_validates_and_runs_back_to_the_same_messages[paper_fd]",
        ),
    ),
    Mutation(
        "ssp_units_after_the_experiment",
        "master/ssp_export.py",
        "    _units(root, system)\n    _default_experiment(root, model, base_step_s)\n",
        "    _default_experiment(root, model, base_step_s)\n    _units(root, system)\n",
        _t(
            "test_ssp.py",
            "test_exported_ssp_validates_and_runs_back_to_the_same_messages[paper_fd]",
        ),
    ),
    Mutation(
        "ssp_source_outside_the_archive",
        "master/ssp_import.py",
        "        name, why = member_name(reference)\n",
        '        name, why = reference, ""\n',
        _t("test_ssp_input.py", "test_a_component_source_outside_the_archive[up]"),
    ),
    Mutation(
        "ssp_boolean_unchecked",
        "master/ssp_import.py",
        "        if text.strip() not in _BOOLEAN:\n",
        "        if False:\n",
        _t("test_ssp_input.py", "test_a_boolean_that_is_not_one"),
    ),
    Mutation(
        "ssp_no_size_limits",
        "master/ssp_archive.py",
        "        problems = self._limits(infos)\n",
        "        problems = []\n",
        _t(
            "test_ssp_input.py",
            "test_an_entry_of_2_gib_of_zeros_is_refused_before_anything_is_unpacked",
        ),
    ),
    Mutation(
        "ssp_unpacked_folder_kept",
        "master/ssp_archive.py",
        "        remove_folders()\n        _live = outer\n",
        "        _live = outer\n",
        _t("test_ssp_input.py", "test_only_the_referenced_fmus_are_unpacked"),
    ),
    Mutation(
        "ssp_problem_at_the_temporary_yaml",
        "master/scenario.py",
        "        if self.origin is not None:\n",
        "        if False:\n",
        _t("test_ssp_input.py", "test_the_scenario_checks_name_the_archive_entry_and_element"),
    ),
    Mutation(
        "user_unit_other_types_not_written",
        "fmu_sources/user_unit.py",
        "self._others[self._kind_of[name]][self._refs[name]] = cast(value)",
        "cast(value)",
        _t("test_user_unit.py", "test_every_type_through_fmpy_simulate"),
    ),
    Mutation(
        "user_unit_step_not_called",
        "fmu_sources/user_unit.py",
        "    def do_step(self, t: float, h: float) -> None:\n        self.step(t, h)  #",
        "    def do_step(self, t: float, h: float) -> None:\n        pass  #",
        _t(
            "test_user_unit.py",
            "test_every_type_through_fmpy_simulate",
            "test_an_error_in_the_step_stops_the_run_with_its_message",
        ),
    ),
    Mutation(
        "user_unit_c_integer_input_as_boolean",
        "fmu_sources/shim/fmi2_python.c",
        "item = PyLong_FromLong(((const fmi2Integer *)in)[i]);",
        "item = PyBool_FromLong(((const fmi2Integer *)in)[i]);",
        _t("test_user_unit.py", "test_every_type_through_fmpy_simulate"),
    ),
    Mutation(
        "user_unit_c_integer_output_as_boolean",
        "fmu_sources/shim/fmi2_python.c",
        "((fmi2Integer *)out)[i] = (fmi2Integer)PyLong_AsLong(item);",
        "((fmi2Integer *)out)[i] = (fmi2Integer)PyObject_IsTrue(item);",
        _t("test_user_unit.py", "test_every_type_through_fmpy_simulate"),
    ),
    Mutation(
        "tutorial_gravity_off_by_a_permille",
        "docs/python_units.md",
        "+ self.model.bias(q, qd)",
        "+ 0.999 * self.model.bias(q, qd)",
        _t("test_user_unit.py", "test_impedance_settles_where_the_spring_balances_the_wrench"),
    ),
)


def repository_files(root: Path) -> list[str]:
    """Tracked files and new ones not ignored (tests written but not yet committed)."""
    listed = subprocess.run(
        ["git", "-C", str(root), "ls-files", "--cached", "--others", "--exclude-standard", "-z"],
        check=True,
        capture_output=True,
        text=True,
    ).stdout
    return [name for name in listed.split("\0") if name and (root / name).is_file()]


def copy_repository(root: Path, dest: Path) -> None:
    for name in repository_files(root):
        target = dest / name
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(root / name, target)


def run_tests(copy: Path, tests: tuple[str, ...]) -> tuple[int, str, float]:
    """pytest on ``tests`` in the copy: (exit code, first failing test or '', wall s)."""
    env = _env(copy)
    start = time.perf_counter()
    try:
        proc = subprocess.run(
            [
                sys.executable,
                "-m",
                "pytest",
                "-x",
                "-q",
                "--tb=no",
                "-rfE",
                "-p",
                "no:cacheprovider",
                *tests,
            ],
            cwd=copy,
            env=env,
            capture_output=True,
            text=True,
            timeout=TIMEOUT_S,
        )
    except subprocess.TimeoutExpired:
        return -1, f"(timeout after {TIMEOUT_S} s)", time.perf_counter() - start
    failed = [
        line.split(" ", 1)[1].split(" - ")[0]
        for line in proc.stdout.splitlines()
        if line.startswith(("FAILED ", "ERROR "))
    ]
    first = failed[0] if failed else ""
    if proc.returncode not in (0, 1) and not first:
        first = f"(pytest exit {proc.returncode}: {proc.stdout.strip().splitlines()[-1:]})"
    return proc.returncode, first, time.perf_counter() - start


def _env(copy: Path) -> dict:
    return dict(
        os.environ,
        PYTHONPATH=str(copy),
        PYTHONDONTWRITEBYTECODE="1",
        SKBUILD_EDITABLE_SKIP=os.pathsep.join(_editable_builds()),
    )


def _editable_builds() -> list[str]:
    """The build folders of this interpreter's editable installs by scikit-build-core: its
    import finder comes before ``PYTHONPATH`` and would import the checkout, not the copy,
    unless the folder is named in ``SKBUILD_EDITABLE_SKIP`` (then the finder steps aside)."""
    return [
        finder.path
        for finder in sys.meta_path
        if type(finder).__name__.startswith("ScikitBuild") and getattr(finder, "path", None)
    ]


def check_imports_from(copy: Path) -> None:
    """The project's packages must come from the copy, not from an installed checkout."""
    code = (
        "import cosim, fmu_sources, master, support; "
        "print('\\n'.join(m.__file__ for m in (cosim, fmu_sources, master, support)))"
    )
    files = subprocess.run(
        [sys.executable, "-c", code],
        cwd=copy,
        env=_env(copy),
        check=True,
        capture_output=True,
        text=True,
    ).stdout.split()
    outside = [f for f in files if not Path(f).resolve().is_relative_to(copy.resolve())]
    if outside:
        raise SystemExit(f"the copy's packages are shadowed by {outside}")


def stale(root: Path) -> list[str]:
    """One line per mutation whose ``old`` text does not occur exactly once in its file of
    ``root`` (the code moved or changed: the mutation would test nothing or the wrong place)."""
    problems = []
    for m in MUTATIONS:
        path = root / m.file
        count = path.read_text().count(m.old) if path.is_file() else 0
        if count != 1:
            where = f"holds its old text {count} times" if path.is_file() else "does not exist"
            problems.append(f"mutation {m.name}: {m.file} {where} (expected once): {m.old!r}")
    return problems


def apply(copy: Path, mutation: Mutation) -> str:
    """Apply the mutation in the copy; returns the original text of the file."""
    path = copy / mutation.file
    text = path.read_text()
    count = text.count(mutation.old)
    if count != 1:
        raise SystemExit(
            f"mutation {mutation.name}: {mutation.file} holds its old text "
            f"{count} times (expected once): {mutation.old!r}"
        )
    path.write_text(text.replace(mutation.old, mutation.new))
    return text


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("names", nargs="*", help="mutations to run (default: all)")
    parser.add_argument("--list", action="store_true", help="list the mutations and exit")
    parser.add_argument(
        "--no-baseline",
        action="store_true",
        help="skip running the selected tests on the unmutated copy",
    )
    args = parser.parse_args(argv)
    by_name = {m.name: m for m in MUTATIONS}
    if args.list:
        for m in MUTATIONS:
            print(f"{m.name:40s} {m.file}")
    else:
        unknown = [n for n in args.names if n not in by_name]
        if unknown:
            parser.error(f"unknown mutation(s) {', '.join(unknown)}; see --list")
    problems = stale(ROOT)
    if problems:  # every mutation, not only the chosen: a stale one is a bug of this list
        print("\n".join(problems), file=sys.stderr)
        print(f"{len(problems)} stale mutation(s): retarget them first", file=sys.stderr)
        return 2
    if args.list:
        return 0
    chosen = [by_name[n] for n in args.names] if args.names else list(MUTATIONS)

    with tempfile.TemporaryDirectory(prefix="cosim_mutations_") as tmp:
        copy = Path(tmp) / "repo"
        copy_repository(ROOT, copy)
        for m in chosen:  # every mutation's text is there before anything runs
            (copy / m.file).write_text(apply(copy, m))
        check_imports_from(copy)
        if not args.no_baseline:
            tests = tuple(dict.fromkeys(t for m in chosen for t in m.tests))
            code, first, wall = run_tests(copy, tests)
            print(
                f"baseline: {len(tests)} test selections on the unmutated copy: "
                f"{'pass' if code == 0 else 'FAIL ' + first} ({wall:.0f} s)",
                flush=True,
            )
            if code != 0:
                return 1
        rows = []
        for m in chosen:
            original = apply(copy, m)
            try:
                code, first, wall = run_tests(copy, m.tests)
            finally:
                (copy / m.file).write_text(original)
            verdict = "survived" if code == 0 else "killed"
            rows.append((m.name, verdict, first or "-", wall))
            print(f"{m.name:40s} {verdict:8s} {wall:5.0f} s  {first or '-'}", flush=True)
    print()
    print(f"{'mutation':40s} {'result':8s} first failing test")
    for name, verdict, first, _ in rows:
        print(f"{name:40s} {verdict:8s} {first}")
    survived = [r for r in rows if r[1] == "survived"]
    print(f"\n{len(rows) - len(survived)} of {len(rows)} mutations killed")
    return 1 if survived else 0


if __name__ == "__main__":
    run_main(main)
