/*
 * The drives unit, six PMSM servo drives in pure C, on the C units' FMI 2.0 front end
 * (native/fmi2_cunit.c): its parameter checks, initial outputs and step.
 *
 * The variables come from the generated header drives_vars.h (fmu_sources/drives/table.py);
 * the physics is pmsm_core.c (a port of cosim/pmsm.py).
 *
 * A communication step [t, t + h) runs h f_pwm PWM periods with the inputs held: tau_m_ref and
 * omega_m constant, the shaft angle theta_m + omega_m (time since t). Outputs: tau_m, i_d, i_q,
 * v_d, v_q, p_elec, p_copper are means over the step; i_a, i_b, i_c the phase currents at its
 * end; duty_* the last period's duties; p_dc the mean DC-bus power of all axes over the step
 * (the inverter is lossless: ideal switches and diodes, so v_dc i_dc = 1.5 v_dq . i_dq at every
 * instant); e_dc, e_copper, e_mech the energies since the start: the integrals of the exact
 * trajectory by the 3-node Gauss-Legendre rule on each segment between switching instants
 * (the reference's period means; relative error about 5e-7 (2 w_e h)^6 for a segment h:
 * < 1e-9 for w_e T < 0.17, i.e. below 300 rad/s motor speed at 10 kHz, 3e-8 at 6000 rpm),
 * summed over the steps with compensation.
 */
#include <math.h>
#include <string.h>

#include "fmi2_cunit.h"
#include "drives_vars.h"
#include "pmsm_core.h"

#define N_AXES 6

CUNIT_CHECK_KINDS();
_Static_assert(VR_pole_pairs_6 == VR_pole_pairs_1 + 5 && VR_R_6 == VR_R_1 + 5 &&
               VR_L_d_6 == VR_L_d_1 + 5 && VR_L_q_6 == VR_L_q_1 + 5 &&
               VR_psi_6 == VR_psi_1 + 5 && VR_tau_peak_6 == VR_tau_peak_1 + 5 &&
               VR_tau_m_ref_6 == VR_tau_m_ref_1 + 5 && VR_theta_m_6 == VR_theta_m_1 + 5 &&
               VR_omega_m_6 == VR_omega_m_1 + 5 && VR_p_copper_6 == VR_p_copper_1 + 5,
               "array variables must have consecutive value references");

static const char *const FIDELITY_NAMES[] = {"ideal", "averaged", "switching"};

/* The unit's own data (in the instance's state block; zero at a reset). */
typedef struct {
    double energy[3], energy_compensation[3]; /* e_dc, e_copper, e_mech (Neumaier sums) */
    Bank bank;
} Data;

static Data *data_of(CUnitInstance *c) { return c->data; }

/* ------------------------------------------------------------ data and outputs -- */

static int fidelity_index(const char *name)
{
    for (int i = 0; i < 3; i++)
        if (strcmp(name, FIDELITY_NAMES[i]) == 0) return i;
    return -1;
}

static void add_energy(Data *d, int which, double value)
{
    /* Neumaier's compensated sum: energies accumulate over many steps */
    const double sum = d->energy[which], total = sum + value;
    if (fabs(sum) >= fabs(value)) d->energy_compensation[which] += (sum - total) + value;
    else d->energy_compensation[which] += (value - total) + sum;
    d->energy[which] = total;
}

static void write_energies(CUnitInstance *c)
{
    const Data *d = data_of(c);
    c->reals[VR_e_dc] = d->energy[0] + d->energy_compensation[0];
    c->reals[VR_e_copper] = d->energy[1] + d->energy_compensation[1];
    c->reals[VR_e_mech] = d->energy[2] + d->energy_compensation[2];
}

static void write_axis(double *r, int k, const PeriodOut *o)
{
    r[VR_tau_m_1 + k] = o->tau_m;
    r[VR_i_d_1 + k] = o->i_d;
    r[VR_i_q_1 + k] = o->i_q;
    r[VR_v_d_1 + k] = o->v_d;
    r[VR_v_q_1 + k] = o->v_q;
    r[VR_i_a_1 + k] = o->i_abc[0];
    r[VR_i_b_1 + k] = o->i_abc[1];
    r[VR_i_c_1 + k] = o->i_abc[2];
    r[VR_duty_a_1 + k] = o->duty[0];
    r[VR_duty_b_1 + k] = o->duty[1];
    r[VR_duty_c_1 + k] = o->duty[2];
    r[VR_p_elec_1 + k] = o->p_elec;
    r[VR_p_copper_1 + k] = o->p_cu;
}

/* The initial outputs (at the exit of initialization mode, and on fmi2GetReal during it, from
 * the parameters and inputs as they are): the ideal drives give the limited torque command at
 * once; the averaged and switching ones start at rest. Only tau_m and i_q depend on an input
 * initially (the table's InitialUnknowns); the duties are those of a zero voltage command. */
static void initial_outputs(CUnitInstance *c)
{
    const int ideal = strcmp(cunit_string(c, VR_fidelity), FIDELITY_NAMES[FIDELITY_IDEAL]) == 0;
    double *r = c->reals;
    for (int k = 0; k < N_AXES; k++) {
        PeriodOut o = {0};
        o.duty[0] = o.duty[1] = o.duty[2] = 0.5;
        if (ideal) {
            const double tau_peak = fabs(r[VR_tau_peak_1 + k]);
            const double k_t = 1.5 * r[VR_pole_pairs_1 + k] * r[VR_psi_1 + k];
            o.tau_m = pmsm_clip(r[VR_tau_m_ref_1 + k], -tau_peak, tau_peak);
            o.i_q = k_t != 0.0 ? o.tau_m / k_t : 0.0;
        }
        write_axis(r, k, &o);
    }
    r[VR_p_dc] = 0.0;
    write_energies(c);
}

/* ---------------------------------------------------------- parameter checks -- */

static int check_positive(CUnitInstance *c, const char *name, double value, const char *what)
{
    if (value > 0.0) return 1;
    LOG_ERROR(c, "fmi2ExitInitializationMode: %s = %.17g: expected a %s > 0", name, value, what);
    return 0;
}

/* Read and check the parameters into the bank; 1 if all are valid (every problem logged). */
static int load_parameters(CUnitInstance *c)
{
    Bank *b = &data_of(c)->bank;
    const double *r = c->reals;
    const char *fidelity_name = cunit_string(c, VR_fidelity);
    int ok = 1;
    const int fidelity = fidelity_index(fidelity_name);
    if (fidelity < 0) {
        LOG_ERROR(c, "fmi2ExitInitializationMode: fidelity = \"%s\": expected one of \"ideal\", "
                  "\"averaged\", \"switching\"", fidelity_name);
        ok = 0;
    }
    static const struct { int vr; const char *what; } per_axis[] = {
        {VR_pole_pairs_1, "number of pole pairs"}, {VR_R_1, "phase resistance (Ohm)"},
        {VR_L_d_1, "d-axis inductance (H)"}, {VR_L_q_1, "q-axis inductance (H)"},
        {VR_psi_1, "PM flux linkage (Wb)"}, {VR_tau_peak_1, "peak torque (N.m)"}};
    for (size_t p = 0; p < sizeof per_axis / sizeof per_axis[0]; p++)
        for (int k = 0; k < N_AXES; k++) {
            const int vr = per_axis[p].vr + k;
            ok &= check_positive(c, DRIVES_REAL_NAMES[vr], r[vr], per_axis[p].what);
        }
    ok &= check_positive(c, "v_dc", r[VR_v_dc], "DC bus voltage (V)");
    const int f_ok = check_positive(c, "f_pwm", r[VR_f_pwm], "PWM frequency (Hz)");
    ok &= f_ok;
    ok &= check_positive(c, "bandwidth_hz", r[VR_bandwidth_hz], "current-loop bandwidth (Hz)");
    if (f_ok && !(r[VR_dead_time] >= 0.0 && r[VR_dead_time] < 0.5 / r[VR_f_pwm])) {
        LOG_ERROR(c, "fmi2ExitInitializationMode: dead_time = %.17g s: expected 0 <= dead_time "
                  "< %.17g s (half the PWM period at f_pwm = %.17g Hz)", r[VR_dead_time],
                  0.5 / r[VR_f_pwm], r[VR_f_pwm]);
        ok = 0;
    }
    const int bits = c->integers[VR_encoder_bits];
    if (bits < 1 || bits > 30) {
        LOG_ERROR(c, "fmi2ExitInitializationMode: encoder_bits = %d: expected an integer in "
                  "1..30 (counts per revolution = 2**encoder_bits)", bits);
        ok = 0;
    }
    if (!ok) return 0;
    b->n_axes = N_AXES;
    b->fidelity = fidelity;
    b->v_dc = r[VR_v_dc];
    b->f_pwm = r[VR_f_pwm];
    b->dead_time = r[VR_dead_time];
    b->bandwidth_hz = r[VR_bandwidth_hz];
    b->encoder_bits = bits;
    for (int k = 0; k < N_AXES; k++) {
        Axis *ax = &b->axis[k];
        ax->p = r[VR_pole_pairs_1 + k];
        ax->R = r[VR_R_1 + k];
        ax->L_d = r[VR_L_d_1 + k];
        ax->L_q = r[VR_L_q_1 + k];
        ax->psi = r[VR_psi_1 + k];
        ax->tau_peak = r[VR_tau_peak_1 + k];
    }
    pmsm_prepare(b);
    return 1;
}

/* --------------------------------------------------------------------- a step -- */

static void run_step(CUnitInstance *c, long n_periods)
{
    Data *d = data_of(c);
    double *r = c->reals;
    Bank *b = &d->bank;
    const double T = b->T;
    double p_dc = 0.0, e_dc = 0.0, e_cu = 0.0, e_mech = 0.0;
    for (int k = 0; k < N_AXES; k++) {
        const double tau_ref = r[VR_tau_m_ref_1 + k];
        const double theta_m = r[VR_theta_m_1 + k];
        const double omega_m = r[VR_omega_m_1 + k];
        PeriodOut o, mean = {0};
        if (b->fidelity == FIDELITY_IDEAL) {
            pmsm_ideal_period(b, k, tau_ref, theta_m + omega_m * ((double)(n_periods - 1) * T),
                              omega_m, &mean);
        } else {
            for (long j = 0; j < n_periods; j++) {
                pmsm_period(b, k, tau_ref, theta_m + omega_m * ((double)j * T), omega_m, &o);
                mean.tau_m += o.tau_m;
                mean.i_d += o.i_d;
                mean.i_q += o.i_q;
                mean.v_d += o.v_d;
                mean.v_q += o.v_q;
                mean.p_elec += o.p_elec;
                mean.p_cu += o.p_cu;
            }
            const double n = (double)n_periods;
            mean.tau_m /= n;
            mean.i_d /= n;
            mean.i_q /= n;
            mean.v_d /= n;
            mean.v_q /= n;
            mean.p_elec /= n;
            mean.p_cu /= n;
            memcpy(mean.i_abc, o.i_abc, sizeof o.i_abc);
            memcpy(mean.duty, o.duty, sizeof o.duty);
        }
        write_axis(r, k, &mean);
        const double duration = (double)n_periods * T;
        p_dc += mean.p_elec;
        e_dc += mean.p_elec * duration;
        e_cu += mean.p_cu * duration;
        e_mech += mean.tau_m * omega_m * duration;
    }
    r[VR_p_dc] = p_dc;
    add_energy(d, 0, e_dc);
    add_energy(d, 1, e_cu);
    add_energy(d, 2, e_mech);
    write_energies(c);
}

/* ------------------------------------------------------- the unit's callbacks -- */

static void initialize(CUnitInstance *c)
{
    Data *d = data_of(c);
    for (int i = 0; i < 3; i++) d->energy[i] = d->energy_compensation[i] = 0.0;
    initial_outputs(c);
    fmi2_log(c, fmi2OK, "logEvents", "fmi2ExitInitializationMode: %s drives, %d axes, "
             "f_pwm = %g Hz", FIDELITY_NAMES[d->bank.fidelity], N_AXES, d->bank.f_pwm);
}

static fmi2Status do_step(CUnitInstance *c, double t, double h)
{
    (void)t;
    const Bank *b = &data_of(c)->bank;
    const double periods = h * b->f_pwm;
    const double n_periods = floor(periods + 0.5);
    if (!(n_periods >= 1.0) || fabs(periods - n_periods) > 1e-9 * n_periods || n_periods > 1e12) {
        LOG_ERROR(c, "fmi2DoStep: communication step size h = %.17g s is not an integer multiple "
                  "of the PWM period 1/f_pwm = %.17g s (h * f_pwm = %.17g)", h, b->T, periods);
        return fmi2Error;
    }
    run_step(c, (long)n_periods);
    return fmi2OK;
}

const CUnit CUNIT = {
    .vars = DRIVES_CUNIT_VARIABLES,
    .data_size = sizeof(Data),
    .string_values = "one of \"ideal\", \"averaged\", \"switching\"",
    .load_parameters = load_parameters,
    .initialize = initialize,
    .initial_outputs = initial_outputs,
    .do_step = do_step,
};
