/*
 * The ideal drives unit in C, on the C units' FMI 2.0 front end (native/fmi2_cunit.c): six
 * ideal torque sources with the drives unit's signals. The variables come from the generated
 * header ideal_drives_vars.h (fmu_sources/ideal_drives TABLE); the Python reference is
 * reference.py (IdealDrivesSlave), whose arithmetic this follows operation by operation, so
 * the two give the same bits.
 *
 * A step [t, t + h) with the inputs as they are at t: tau_m = tau_m_ref within +-tau_peak,
 * i_q = tau_m / k_t, p_elec = tau_m omega_m, p_dc the sum of the six (from 0, in axis order),
 * e_dc = e_mech += p_dc h (a plain sum over the steps). The other outputs (i_d, voltages,
 * phase currents, duties, copper loss) stay 0: the source is lossless and models no motor.
 * The ranges of the table (k_t, tau_peak > 0 among them) are the front end's, on set.
 */
#include "fmi2_cunit.h"
#include "ideal_drives_vars.h"

#define N_AXES 6

CUNIT_CHECK_KINDS();
_Static_assert(VR_k_t_6 == VR_k_t_1 + 5 && VR_tau_peak_6 == VR_tau_peak_1 + 5 &&
                   VR_tau_m_ref_6 == VR_tau_m_ref_1 + 5 && VR_omega_m_6 == VR_omega_m_1 + 5 &&
                   VR_tau_m_6 == VR_tau_m_1 + 5 && VR_i_q_6 == VR_i_q_1 + 5 &&
                   VR_p_elec_6 == VR_p_elec_1 + 5,
               "array variables must have consecutive value references");

/* The unit's own data (in the instance's state block; zero at a reset). */
typedef struct {
    double energy; /* J: e_dc = e_mech */
} Data;

/* numpy.clip for finite values */
static double clip(double x, double lo, double hi) { return x < lo ? lo : (x > hi ? hi : x); }

/* The outputs from the inputs as they are; the energy grows by p_dc h. */
static void publish(CUnitInstance *c, double h)
{
    double *r = c->reals;
    Data *d = c->data;
    double p_dc = 0.0;
    for (int k = 0; k < N_AXES; k++) {
        const double peak = r[VR_tau_peak_1 + k];
        const double tau = clip(r[VR_tau_m_ref_1 + k], -peak, peak);
        const double power = tau * r[VR_omega_m_1 + k];
        r[VR_tau_m_1 + k] = tau;
        r[VR_i_q_1 + k] = tau / r[VR_k_t_1 + k];
        r[VR_p_elec_1 + k] = power;
        p_dc += power;
    }
    d->energy += p_dc * h;
    r[VR_p_dc] = p_dc;
    r[VR_e_dc] = d->energy;
    r[VR_e_mech] = d->energy;
}

/* Nothing to check beyond the table's ranges. */
static int load_parameters(CUnitInstance *c)
{
    (void)c;
    return 1;
}

/* The initial outputs: the limited torque command at once, no energy yet (also on fmi2GetReal
 * in Initialization Mode, from the inputs as they are). */
static void initialize(CUnitInstance *c)
{
    ((Data *)c->data)->energy = 0.0;
    publish(c, 0.0);
    fmi2_log(c, fmi2OK, "logEvents", "fmi2ExitInitializationMode: ideal drives, %d axes", N_AXES);
}

static void initial_outputs(CUnitInstance *c)
{
    ((Data *)c->data)->energy = 0.0;
    publish(c, 0.0);
}

static fmi2Status do_step(CUnitInstance *c, double t, double h)
{
    (void)t;
    publish(c, h);
    return fmi2OK;
}

const CUnit CUNIT = {
    .vars = IDEAL_DRIVES_CUNIT_VARIABLES,
    .data_size = sizeof(Data),
    CUNIT_CALLBACKS,
};
