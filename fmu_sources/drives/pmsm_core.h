/*
 * PMSM servo drives in C: the physics of cosim/pmsm.py (drive_step), one PWM period at a time.
 *
 * No FMI here: drives.c is the front end. Every function works on one axis (Axis) of a bank of
 * drives sharing the inverter data (Bank); nothing is global, so instances never interfere.
 * SI units throughout (A, V, ohm, H, Wb, rad, s, N*m, W). See cosim/pmsm.py for the model and
 * the design choices; the comments here name the reference function each part ports.
 */
#ifndef PMSM_CORE_H
#define PMSM_CORE_H

#define PMSM_MAX_AXES 6
#define PMSM_PHI 14 /* entries of exp(A tau) that matter: rows 0-1, and the u block */

/* internal to the FMU's shared library: not exported, so calls inside it can be inlined */
#if defined(__GNUC__)
#define PMSM_API __attribute__((visibility("hidden")))
#else
#define PMSM_API
#endif

/* Bank.fidelity */
enum { PMSM_IDEAL = 0, PMSM_AVERAGED = 1, PMSM_SWITCHING = 2 };

/* Per-axis data, derived gains, the discrete state and the cache of transition matrices. */
typedef struct {
    /* motor data */
    double R, L_d, L_q, psi, p, tau_peak;
    /* derived (pmsm_prepare) */
    double k_t, i_max;         /* N*m/A, A */
    double kp[2], ki[2], a[2]; /* PI gains (d, q) and exp(-R T / L) */
    /* state (DriveState): currents at t_k, integrators, command being applied, prediction */
    double i_dq[2], integrator[2], v_ab_cmd[2], i_dq_model[2];
    /* transition matrices exp(A tau) for the cached electrical speed (pmsm_core.c) */
    int cache_valid;
    double cache_omega_e;
    int isotropic;                 /* L_d == L_q */
    double m_mean, K[4], delta;    /* M = m_mean I + K, K^2 = delta I */
    double y_u[4], y_e[2];         /* the particular solution i_p = Y z (2x2 and 2x1) */
    double phi_fixed[4][PMSM_PHI]; /* at tau = c_1 T, c_2 T, c_3 T (Gauss nodes) and T */
} Axis;

typedef struct {
    int n_axes;
    int fidelity;
    double v_dc, f_pwm, dead_time, bandwidth_hz;
    int encoder_bits;
    /* derived */
    double T, v_max, duty_max, omega_c, counts;
    double gl_nodes[3], gl_weights[3], fractions[4], gl_half;
    Axis axis[PMSM_MAX_AXES];
} Bank;

/* One PWM period's outputs of one axis (DriveOutputs): means over the period unless stated. */
typedef struct {
    double tau_m, i_d, i_q, v_d, v_q, p_elec, p_cu;
    double i_abc[3]; /* at the period's end */
    double duty[3];  /* duties applied in the period */
} PeriodOut;

/* Derived quantities (gains, limits) from the parameters; resets the state and the cache. */
PMSM_API void pmsm_prepare(Bank *bank);

/* Drives at rest: no current, empty integrators, no voltage (initial_state). */
PMSM_API void pmsm_reset_state(Bank *bank);

/* One period [t_k, t_k + T) of axis k, fidelity averaged or switching (drive_step):
 * tau_m_ref N*m, theta_m rad at t_k, omega_m rad/s held. */
PMSM_API void pmsm_period(Bank *bank, int k, double tau_m_ref, double theta_m, double omega_m,
                          PeriodOut *out);

/* Ideal torque source: tau_m = tau_m_ref within +-tau_peak, i_d = 0, lossless motor voltages
 * (v_d = -w_e L_q i_q, v_q = w_e psi), so p_elec = tau_m omega_m. theta_m at the period start. */
PMSM_API void pmsm_ideal_period(const Bank *bank, int k, double tau_m_ref, double theta_m,
                                double omega_m, PeriodOut *out);

/* Helpers shared with the front end. */
PMSM_API double pmsm_clip(double x, double lo, double hi);
PMSM_API void pmsm_dq_to_abc(const double x_dq[2], double theta_e, double x_abc[3]);
PMSM_API void pmsm_svpwm_duty(const Bank *bank, const double v_ab[2], double duty[3]);

#endif /* PMSM_CORE_H */
