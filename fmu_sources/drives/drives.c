/*
 * The drives unit, six PMSM servo drives in pure C, on the C units' FMI 2.0 front end
 * (native/fmi2_cunit.c): its parameter checks, initial outputs and step.
 *
 * The variables come from the generated header drives_vars.h (fmu_sources/drives/variables.yaml);
 * the physics is pmsm_core.c (a port of cosim/pmsm.py).
 *
 * The drives are a sampled system: the FOC samples the currents, the encoder and the torque
 * command once per PWM period, at the instants t0 + k / f_pwm of a PWM clock that starts at
 * the start time t0 and runs on across the communication steps, and each period is integrated
 * with the inputs of its sampling instant held: tau_m_ref and omega_m constant, the shaft
 * angle theta_m + omega_m (time since the step's start). A step [t, t + h) of any size
 * completes the periods whose end falls inside it (to CLOCK_TOLERANCE of a period: a step that
 * ends within 1e-6 of a period on the period's end completes it); a period that begins inside
 * the step and ends after it is carried into the next step with the inputs of its start. So a
 * step of a whole number of periods on the clock runs exactly those periods (as it always did),
 * a step of 1.5 periods completes one and begins the next, and a step that completes none (a
 * tiny last step) leaves the outputs as they are: a sampled system's outputs change at its
 * samples. Outputs: tau_m, i_d, i_q, v_d, v_q, p_elec, p_copper are means over the periods
 * the step completed; i_a, i_b, i_c the phase currents at the last one's end; duty_* its
 * duties; p_dc the mean DC-bus power of all axes over them (the inverter is lossless: ideal
 * switches and diodes, so v_dc i_dc = 1.5 v_dq . i_dq at every instant); e_dc, e_copper,
 * e_mech the energies up to the last completed period: the integrals of the exact trajectory
 * by the 3-node Gauss-Legendre rule on each segment between switching instants (the
 * reference's period means; relative error about 5e-7 (2 w_e h)^6 for a segment h: < 1e-9 for
 * w_e T < 0.17, i.e. below 300 rad/s motor speed at 10 kHz, 3e-8 at 6000 rpm), summed over
 * the steps with compensation. A step of more than MAX_PERIODS_PER_STEP periods is refused
 * with a message (its time would be unbounded).
 *
 * Parameter checks: the ranges of the table (every parameter and input has a min and max) are
 * the front end's, on set; here only what a range cannot say (dead_time below half the
 * period). fidelity is an Enumeration (the generated FIDELITY_* values).
 */
#include <float.h>
#include <math.h>
#include <string.h>

#include "fmi2_cunit.h"
#include "drives_vars.h"
#include "pmsm_core.h"

#define N_AXES 6
/* a step end within this fraction of a PWM period of a period's end completes that period */
#define CLOCK_TOLERANCE 1e-6
/* the most PWM periods one step may complete: 1e4 s at 10 kHz, minutes of computation */
#define MAX_PERIODS_PER_STEP 100000000LL

CUNIT_CHECK_KINDS();
_Static_assert(VR_pole_pairs_6 == VR_pole_pairs_1 + 5 && VR_R_6 == VR_R_1 + 5 &&
                   VR_L_d_6 == VR_L_d_1 + 5 && VR_L_q_6 == VR_L_q_1 + 5 &&
                   VR_psi_6 == VR_psi_1 + 5 && VR_tau_peak_6 == VR_tau_peak_1 + 5 &&
                   VR_tau_m_ref_6 == VR_tau_m_ref_1 + 5 && VR_theta_m_6 == VR_theta_m_1 + 5 &&
                   VR_omega_m_6 == VR_omega_m_1 + 5 && VR_p_copper_6 == VR_p_copper_1 + 5,
               "array variables must have consecutive value references");

/* The unit's own data (in the instance's state block; zero at a reset). */
typedef struct {
    double energy[3], energy_compensation[3]; /* e_dc, e_copper, e_mech (Neumaier sums) */
    /* the PWM clock: its origin t0 (s, the start time) and the periods completed since */
    double t0;
    long long periods_done;
    /* 1 when period periods_done began in an earlier step; then its inputs at its start */
    int carried;
    double carried_tau[N_AXES], carried_theta[N_AXES], carried_omega[N_AXES];
    Bank bank;
} Data;

static Data *data_of(CUnitInstance *c) { return c->data; }

/* ------------------------------------------------------------ data and outputs -- */

/* The physics' fidelity (pmsm_core.h) of the fidelity Enumeration's value. */
static int pmsm_fidelity(int fidelity)
{
    switch (fidelity) {
    case FIDELITY_IDEAL:
        return PMSM_IDEAL;
    case FIDELITY_SWITCHING:
        return PMSM_SWITCHING;
    default:
        return PMSM_AVERAGED; /* FIDELITY_AVERAGED: the front end sets no other value */
    }
}

static void add_energy(Data *d, int which, double value)
{
    /* Neumaier's compensated sum: energies accumulate over many steps */
    const double sum = d->energy[which], total = sum + value;
    if (fabs(sum) >= fabs(value))
        d->energy_compensation[which] += (sum - total) + value;
    else
        d->energy_compensation[which] += (value - total) + sum;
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
    const int ideal = c->integers[VR_fidelity] == FIDELITY_IDEAL;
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

/* Read the parameters (each inside its range: the front end's checks on set) into the bank,
 * checking what the ranges cannot say; 1 if all are valid (every problem logged). */
static int load_parameters(CUnitInstance *c)
{
    Bank *b = &data_of(c)->bank;
    const double *r = c->reals;
    if (!(r[VR_dead_time] < 0.5 / r[VR_f_pwm])) {
        LOG_ERROR(c,
                  "fmi2ExitInitializationMode: dead_time = %.17g s: expected dead_time "
                  "< %.17g s (half the PWM period at f_pwm = %.17g Hz)",
                  r[VR_dead_time], 0.5 / r[VR_f_pwm], r[VR_f_pwm]);
        return 0;
    }
    b->n_axes = N_AXES;
    b->fidelity = pmsm_fidelity(c->integers[VR_fidelity]);
    b->v_dc = r[VR_v_dc];
    b->f_pwm = r[VR_f_pwm];
    b->dead_time = r[VR_dead_time];
    b->bandwidth_hz = r[VR_bandwidth_hz];
    b->encoder_bits = c->integers[VR_encoder_bits];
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

/* The PWM periods a step completes, on the clock (see the top of the file). */
typedef struct {
    int with_carried; /* the carried period completes first (its latched inputs) */
    long long n_new;  /* then n_new periods that begin in this step (its inputs) */
    double phase;     /* the first of them begins phase periods after the step's start */
} StepPeriods;

/* sum += weight o for the outputs that are means over the periods */
static void add_outputs(PeriodOut *sum, const PeriodOut *o, double weight)
{
    sum->tau_m += weight * o->tau_m;
    sum->i_d += weight * o->i_d;
    sum->i_q += weight * o->i_q;
    sum->v_d += weight * o->v_d;
    sum->v_q += weight * o->v_q;
    sum->p_elec += weight * o->p_elec;
    sum->p_cu += weight * o->p_cu;
}

static void divide_outputs(PeriodOut *sum, double n)
{
    sum->tau_m /= n;
    sum->i_d /= n;
    sum->i_q /= n;
    sum->v_d /= n;
    sum->v_q /= n;
    sum->p_elec /= n;
    sum->p_cu /= n;
}

/* The ideal drives over the step's periods of axis k: every period of one set of inputs gives
 * the same outputs but for the angle, so the carried period and the last new one stand for
 * all. Returns the outputs (means) in *mean, and tau_m omega_m over the periods' time in
 * *work. */
static void ideal_periods(const Data *d, int k, const StepPeriods *sp, double tau_ref,
                          double theta_m, double omega_m, PeriodOut *mean, double *work)
{
    const Bank *b = &d->bank;
    const double T = b->T;
    PeriodOut carried, o;
    if (sp->with_carried)
        pmsm_ideal_period(b, k, d->carried_tau[k], d->carried_theta[k], d->carried_omega[k],
                          &carried);
    if (sp->n_new > 0)
        pmsm_ideal_period(b, k, tau_ref,
                          theta_m + omega_m * ((sp->phase + (double)(sp->n_new - 1)) * T), omega_m,
                          &o);
    if (!sp->with_carried) {
        *mean = o;
        *work = o.tau_m * omega_m * ((double)sp->n_new * T);
        return;
    }
    *work = carried.tau_m * d->carried_omega[k] * T;
    if (sp->n_new == 0) {
        *mean = carried;
        return;
    }
    *work += o.tau_m * omega_m * ((double)sp->n_new * T);
    PeriodOut sum = {0};
    add_outputs(&sum, &carried, 1.0);
    add_outputs(&sum, &o, (double)sp->n_new);
    divide_outputs(&sum, 1.0 + (double)sp->n_new);
    memcpy(sum.i_abc, o.i_abc, sizeof o.i_abc);
    memcpy(sum.duty, o.duty, sizeof o.duty);
    *mean = sum;
}

/* The averaged or switching drives over the step's periods of axis k, in time order: the
 * outputs' means in *mean (phase currents and duties of the last), tau_m omega_m over the
 * periods' time in *work. */
static void modelled_periods(Data *d, int k, const StepPeriods *sp, double tau_ref, double theta_m,
                             double omega_m, PeriodOut *mean, double *work)
{
    Bank *b = &d->bank;
    const double T = b->T;
    PeriodOut o, sum = {0};
    double tau_new = 0.0;
    *work = 0.0;
    if (sp->with_carried) {
        pmsm_period(b, k, d->carried_tau[k], d->carried_theta[k], d->carried_omega[k], &o);
        add_outputs(&sum, &o, 1.0);
        *work = o.tau_m * d->carried_omega[k] * T;
    }
    for (long long j = 0; j < sp->n_new; j++) {
        pmsm_period(b, k, tau_ref, theta_m + omega_m * ((sp->phase + (double)j) * T), omega_m, &o);
        add_outputs(&sum, &o, 1.0);
        tau_new += o.tau_m;
    }
    if (sp->n_new > 0) {
        const double duration = (double)sp->n_new * T;
        *work = sp->with_carried ? *work + tau_new / (double)sp->n_new * omega_m * duration
                                 : sum.tau_m / (double)sp->n_new * omega_m * duration;
    }
    divide_outputs(&sum, (double)sp->with_carried + (double)sp->n_new);
    memcpy(sum.i_abc, o.i_abc, sizeof o.i_abc);
    memcpy(sum.duty, o.duty, sizeof o.duty);
    *mean = sum;
}

/* Run the periods the step completes and write the outputs (means over them) and energies. */
static void run_periods(CUnitInstance *c, const StepPeriods *sp)
{
    Data *d = data_of(c);
    double *r = c->reals;
    const double duration = ((double)sp->with_carried + (double)sp->n_new) * d->bank.T;
    double p_dc = 0.0, e_dc = 0.0, e_cu = 0.0, e_mech = 0.0;
    for (int k = 0; k < N_AXES; k++) {
        const double tau_ref = r[VR_tau_m_ref_1 + k];
        const double theta_m = r[VR_theta_m_1 + k];
        const double omega_m = r[VR_omega_m_1 + k];
        PeriodOut mean;
        double work;
        if (d->bank.fidelity == PMSM_IDEAL)
            ideal_periods(d, k, sp, tau_ref, theta_m, omega_m, &mean, &work);
        else
            modelled_periods(d, k, sp, tau_ref, theta_m, omega_m, &mean, &work);
        write_axis(r, k, &mean);
        p_dc += mean.p_elec;
        e_dc += mean.p_elec * duration;
        e_cu += mean.p_cu * duration;
        e_mech += work;
    }
    r[VR_p_dc] = p_dc;
    add_energy(d, 0, e_dc);
    add_energy(d, 1, e_cu);
    add_energy(d, 2, e_mech);
    write_energies(c);
}

/* The inputs of the period that begins phase periods after the step's start and ends after
 * it, kept for the step that completes it. */
static void carry_period(CUnitInstance *c, double phase)
{
    Data *d = data_of(c);
    const double *r = c->reals;
    for (int k = 0; k < N_AXES; k++) {
        d->carried_tau[k] = r[VR_tau_m_ref_1 + k];
        d->carried_omega[k] = r[VR_omega_m_1 + k];
        d->carried_theta[k] = r[VR_theta_m_1 + k] + r[VR_omega_m_1 + k] * (phase * d->bank.T);
    }
    d->carried = 1;
}

/* ------------------------------------------------------- the unit's callbacks -- */

static void initialize(CUnitInstance *c)
{
    Data *d = data_of(c);
    for (int i = 0; i < 3; i++) d->energy[i] = d->energy_compensation[i] = 0.0;
    d->t0 = c->core->progress.time; /* the PWM clock starts at the start time */
    d->periods_done = 0;
    d->carried = 0;
    initial_outputs(c);
    fmi2_log(c, fmi2OK, "logEvents",
             "fmi2ExitInitializationMode: %s drives, %d axes, "
             "f_pwm = %g Hz",
             FIDELITY_ITEMS[c->integers[VR_fidelity]], N_AXES, d->bank.f_pwm);
}

/* The step [t, t + h) on the PWM clock: the periods it completes, the one it begins and
 * carries into the next step. */
static fmi2Status do_step(CUnitInstance *c, double t, double h)
{
    Data *d = data_of(c);
    const double f = d->bank.f_pwm;
    const double start = (t - d->t0) * f, end = (t + h - d->t0) * f; /* in periods */
    if (!(end < 0x1p53)) {
        LOG_ERROR(c,
                  "fmi2DoStep: t + h = %.17g s is %.17g PWM periods after the start: beyond "
                  "what the PWM clock counts (2^53)",
                  t + h, end);
        return fmi2Error;
    }
    const double tolerance = CLOCK_TOLERANCE + 4.0 * DBL_EPSILON * end;
    const long long n_end = (long long)floor(end + tolerance); /* completed by the step's end */
    const long long n_done = n_end > d->periods_done ? n_end : d->periods_done;
    if (n_done - d->periods_done > MAX_PERIODS_PER_STEP) {
        LOG_ERROR(c,
                  "fmi2DoStep: the step h = %.17g s spans %lld PWM periods (f_pwm = %.17g "
                  "Hz); one step may complete at most %lld: take shorter steps",
                  h, n_done - d->periods_done, f, MAX_PERIODS_PER_STEP);
        return fmi2Error;
    }
    StepPeriods sp = {0, 0, 0.0};
    const long long first_new = d->periods_done + d->carried; /* the first to begin now */
    double phase = (double)first_new - start;
    if (phase < tolerance) phase = 0.0; /* it begins at the step's start */
    if (n_done > d->periods_done) {
        sp.with_carried = d->carried;
        sp.n_new = n_done - first_new;
        sp.phase = phase;
        run_periods(c, &sp);
        d->periods_done = n_done;
        d->carried = 0;
    }
    if (!d->carried && (double)d->periods_done < end - tolerance) /* begun, not completed */
        carry_period(c, phase + (double)sp.n_new);
    return fmi2OK;
}

const CUnit CUNIT = {
    .vars = DRIVES_CUNIT_VARIABLES,
    .data_size = sizeof(Data),
    CUNIT_CALLBACKS,
};
