/*
 * PMSM servo drives: FOC current loops, SVPWM inverter (averaged or switching with dead time),
 * exact integration of the dq motor model. A port of cosim/pmsm.py (drive_step); each function
 * names the reference function it follows and does the same operations in the same order, but
 * for the transition matrices (a closed form here, a Taylor series there), so the results
 * agree to rounding (~1e-13 relative, tests/test_drives_fmu.py).
 *
 * Speed: the electrical system matrix A depends on the axis' electrical speed only, which the
 * front end holds constant over a communication step; what depends on it alone (the particular
 * solution Y, the averaged period's transition matrices) is cached per speed (Axis.cache_*).
 * A transition matrix exp(A tau) is a closed form in exp(-R tau / L) and the rotation by
 * w tau (phi_at), and a switching segment needs two of them: its Gauss nodes and its end are
 * reached by the steps c_1 h, d h, d h, c_1 h (d = 1/2 - c_1).
 */
#include "pmsm_core.h"

#include <math.h>
#include <string.h>

static const double PI = 3.141592653589793; /* numpy.pi */

/* COMPACT: a transition matrix exp(A tau) (5x5) is kept as its 14 entries that are not 0 or 1
 * by structure: rows 0-1 (all 5 columns), then (2,2) (2,3) (3,2) (3,3); row 4 is (0 0 0 0 1)
 * and rows 2-3 are 0 in columns 0, 1 and 4. */

double pmsm_clip(double x, double lo, double hi)
{
    /* numpy.clip for finite values */
    return x < lo ? lo : (x > hi ? hi : x);
}

static double sqrt3(void) { return sqrt(3.0); }

/* ------------------------------------------------------------ transforms (Clarke/Park) -- */

static void clarke(const double abc[3], double ab[2])
{
    ab[0] = (2.0 * abc[0] - abc[1] - abc[2]) / 3.0;
    ab[1] = (abc[1] - abc[2]) / sqrt3();
}

static void inverse_clarke(const double ab[2], double abc[3])
{
    const double s3 = sqrt3();
    abc[0] = ab[0];
    abc[1] = -0.5 * ab[0] + 0.5 * s3 * ab[1];
    abc[2] = -0.5 * ab[0] - 0.5 * s3 * ab[1];
}

static void park_cs(const double ab[2], double c, double s, double dq[2])
{
    dq[0] = c * ab[0] + s * ab[1];
    dq[1] = -s * ab[0] + c * ab[1];
}

static void inverse_park_cs(const double dq[2], double c, double s, double ab[2])
{
    ab[0] = c * dq[0] - s * dq[1];
    ab[1] = s * dq[0] + c * dq[1];
}

void pmsm_dq_to_abc(const double x_dq[2], double theta_e, double x_abc[3])
{
    double ab[2];
    inverse_park_cs(x_dq, cos(theta_e), sin(theta_e), ab);
    inverse_clarke(ab, x_abc);
}

/* ------------------------------------------------------------------------ parameters -- */

void pmsm_reset_state(Bank *bank)
{
    for (int k = 0; k < bank->n_axes; k++) {
        Axis *ax = &bank->axis[k];
        for (int c = 0; c < 2; c++)
            ax->i_dq[c] = ax->integrator[c] = ax->v_ab_cmd[c] = ax->i_dq_model[c] = 0.0;
        ax->cache_valid = 0;
    }
}

void pmsm_prepare(Bank *bank)
{
    const double T = 1.0 / bank->f_pwm; /* DriveParams.T_pwm */
    bank->T = T;
    bank->v_max = bank->v_dc / sqrt3();
    bank->duty_max = 1.0 - 2.0 * bank->dead_time * bank->f_pwm;
    bank->omega_c = 2.0 * PI * bank->bandwidth_hz;
    bank->counts = ldexp(1.0, bank->encoder_bits);
    /* Gauss-Legendre nodes and weights on [0, 1] (_GL_NODES, _GL_WEIGHTS, _FRACTIONS) */
    const double half = 0.5 * sqrt(0.6);
    bank->gl_half = half;
    bank->gl_nodes[0] = 0.5 - half;
    bank->gl_nodes[1] = 0.5;
    bank->gl_nodes[2] = 0.5 + half;
    bank->gl_weights[0] = bank->gl_weights[2] = 5.0 / 18.0;
    bank->gl_weights[1] = 8.0 / 18.0;
    for (int i = 0; i < 3; i++) bank->fractions[i] = bank->gl_nodes[i];
    bank->fractions[3] = 1.0;
    const double pole = exp(-bank->omega_c * T);
    for (int k = 0; k < bank->n_axes; k++) {
        Axis *ax = &bank->axis[k];
        ax->k_t = 1.5 * ax->p * ax->psi;
        ax->i_max = ax->tau_peak / ax->k_t;
        const double L[2] = {ax->L_d, ax->L_q};
        for (int c = 0; c < 2; c++) { /* current_pi_gains */
            ax->a[c] = exp(-ax->R * T / L[c]);
            ax->kp[c] = ax->R * (1.0 - pole) / (1.0 - ax->a[c]);
            ax->ki[c] = ax->R * (1.0 - pole) / T;
        }
    }
    pmsm_reset_state(bank);
}

/* --------------------------------------------------- transition matrices exp(A tau) -- */

/* The electrical ODE between two switching instants (electrical_matrix), xi = [i; z] with
 * i = [i_d, i_q] and z = [u_d, u_q, e], is block triangular:
 *
 *     di/dt = M i + N z,   dz/dt = G z,
 *     M = [[-R/L_d, w L_q/L_d], [-w L_d/L_q, -R/L_q]],  N = [[1/L_d, 0, 0], [0, 1/L_q, -1/L_q]],
 *     G = [[0, w, 0], [-w, 0, 0], [0, 0, 0]]   (u rotates at -w in the rotor frame, e = w psi).
 *
 * With Y (2x3) solving the Sylvester equation M Y - Y G = -N, i_p = Y z is the forced
 * (particular) solution, and the exact solution is
 *
 *     i(tau) = exp(M tau) (i(0) - Y z(0)) + Y exp(G tau) z(0),
 *
 * so exp(A tau) = [[E, Y Z - E Y], [0, Z]] with E = exp(M tau) (2x2, closed form) and
 * Z = exp(G tau) = diag(rotation by w tau, 1). Y exists because M's eigenvalues have negative
 * real parts (R > 0) and G's are 0 and +-j w. This equals cosim.pmsm.transition_matrices (a
 * Taylor series) to rounding, at any speed, for a few exp/sin/cos per matrix. */

/* Y for the axis' cached speed: the e column from M y_e = -N_e, the u block from the 4x4
 * linear system of M Y_u - Y_u G_u = -N_u (Gaussian elimination, partial pivoting). */
static void solve_particular(Axis *ax, const double M[4], double w)
{
    const double det = M[0] * M[3] - M[1] * M[2]; /* R^2 / (L_d L_q) + w^2 > 0 */
    const double n_e = -1.0 / ax->L_q;            /* N_e = (0, n_e) */
    ax->y_e[0] = M[1] * n_e / det;                /* y_e = -M^-1 N_e */
    ax->y_e[1] = -M[0] * n_e / det;
    /* unknowns y = (Y00, Y01, Y10, Y11); row (i, j): sum_l M_il Y_lj - (Y G_u)_ij = -N_ij
     * with (Y G_u)_i0 = -w Y_i1, (Y G_u)_i1 = w Y_i0 */
    double S[4][5] = {{0}};
    for (int i = 0; i < 2; i++)
        for (int j = 0; j < 2; j++) {
            double *row = S[2 * i + j];
            for (int l = 0; l < 2; l++) row[2 * l + j] += M[2 * i + l];
            if (j == 0)
                row[2 * i + 1] += w;
            else
                row[2 * i + 0] -= w;
            row[4] = (i == j) ? -1.0 / (i == 0 ? ax->L_d : ax->L_q) : 0.0;
        }
    for (int col = 0; col < 4; col++) {
        int pivot = col;
        for (int r = col + 1; r < 4; r++)
            if (fabs(S[r][col]) > fabs(S[pivot][col])) pivot = r;
        if (pivot != col)
            for (int c = 0; c < 5; c++) {
                const double t = S[col][c];
                S[col][c] = S[pivot][c];
                S[pivot][c] = t;
            }
        for (int r = col + 1; r < 4; r++) {
            const double f = S[r][col] / S[col][col];
            for (int c = col; c < 5; c++) S[r][c] -= f * S[col][c];
        }
    }
    for (int r = 3; r >= 0; r--) {
        double v = S[r][4];
        for (int c = r + 1; c < 4; c++) v -= S[r][c] * ax->y_u[c];
        ax->y_u[r] = v / S[r][r];
    }
}

/* cos(r) - 1 without cancellation, from C = cos(r) (or cosh(r)) and S r = sin(r) (sinh(r)):
 * 1 - cos^2 = sin^2, so C - 1 = (S r)^2 sign / (1 + C) while C > 0. */
static double cos_minus_1(double C, double S_r_squared_signed)
{
    return C > 0.0 ? S_r_squared_signed / (1.0 + C) : C - 1.0;
}

/* exp(A tau) as its 14 compact entries (see COMPACT) for the cached speed. The columns of u
 * and e are formed as Y (Z - I) - (E - I) Y from E - I and Z - I computed without cancellation
 * (expm1, cos - 1 by the half-angle identity), so that they keep full relative precision
 * even for the tiny segments between nearly simultaneous switching instants. */
static void phi_at(const Axis *ax, double tau, double phi[PMSM_PHI])
{
    const double w = ax->cache_omega_e;
    const double c = cos(w * tau), s = sin(w * tau);
    const double cm1 = cos_minus_1(c, -s * s);
    const double gm1 = expm1(ax->m_mean * tau), g = 1.0 + gm1;
    double Em1[4];       /* exp(M tau) - I */
    if (ax->isotropic) { /* L_d = L_q: M = -R/L I + w J, exp(M tau) = e^(-R tau/L) rotation */
        const double diagonal = gm1 * c + cm1;
        Em1[0] = diagonal;
        Em1[1] = g * s;
        Em1[2] = -g * s;
        Em1[3] = diagonal;
    } else { /* M = m I + K with K^2 = delta I: exp(M tau) = e^(m tau) (C I + tau S K) */
        const double x = ax->delta * tau * tau;
        double C, S;
        if (fabs(x) < 1e-8) {
            C = 1.0 + 0.5 * x;
            S = 1.0 + x / 6.0;
        } else if (x > 0.0) {
            const double r = sqrt(x);
            C = cosh(r);
            S = sinh(r) / r;
        } else {
            const double r = sqrt(-x);
            C = cos(r);
            S = sin(r) / r;
        }
        const double diagonal = gm1 * C + cos_minus_1(C, S * S * x);
        const double gS = g * tau * S;
        Em1[0] = diagonal + gS * ax->K[0];
        Em1[1] = gS * ax->K[1];
        Em1[2] = gS * ax->K[2];
        Em1[3] = diagonal + gS * ax->K[3];
    }
    const double *Y = ax->y_u, *y = ax->y_e;
    phi[0] = 1.0 + Em1[0];
    phi[1] = Em1[1];
    phi[5] = Em1[2];
    phi[6] = 1.0 + Em1[3];
    /* Y_u (Z_u - I) - (E - I) Y_u with Z_u - I = [[cm1, s], [-s, cm1]] */
    phi[2] = (Y[0] * cm1 - Y[1] * s) - (Em1[0] * Y[0] + Em1[1] * Y[2]);
    phi[3] = (Y[0] * s + Y[1] * cm1) - (Em1[0] * Y[1] + Em1[1] * Y[3]);
    phi[7] = (Y[2] * cm1 - Y[3] * s) - (Em1[2] * Y[0] + Em1[3] * Y[2]);
    phi[8] = (Y[2] * s + Y[3] * cm1) - (Em1[2] * Y[1] + Em1[3] * Y[3]);
    /* -(E - I) y_e */
    phi[4] = -(Em1[0] * y[0] + Em1[1] * y[1]);
    phi[9] = -(Em1[2] * y[0] + Em1[3] * y[1]);
    phi[10] = c;
    phi[11] = s;
    phi[12] = -s;
    phi[13] = c;
}

/* xi <- exp(A tau) xi for the compact matrix (e = xi[4] is constant). */
static void apply_phi(const double phi[PMSM_PHI], const double xi[5], double out[5])
{
    out[0] = phi[0] * xi[0] + phi[1] * xi[1] + phi[2] * xi[2] + phi[3] * xi[3] + phi[4] * xi[4];
    out[1] = phi[5] * xi[0] + phi[6] * xi[1] + phi[7] * xi[2] + phi[8] * xi[3] + phi[9] * xi[4];
    out[2] = phi[10] * xi[2] + phi[11] * xi[3];
    out[3] = phi[12] * xi[2] + phi[13] * xi[3];
    out[4] = xi[4];
}

/* The structure of exp(A tau) and the fixed-offset matrices for electrical speed w (cached:
 * the speed is held over a communication step). */
static void ensure_cache(const Bank *bank, Axis *ax, double w)
{
    if (ax->cache_valid && ax->cache_omega_e == w) return;
    const double T = bank->T;
    const double M[4] = {-ax->R / ax->L_d, w * ax->L_q / ax->L_d, -w * ax->L_d / ax->L_q,
                         -ax->R / ax->L_q};
    ax->isotropic = ax->L_d == ax->L_q;
    ax->m_mean = 0.5 * (M[0] + M[3]);
    ax->K[0] = M[0] - ax->m_mean;
    ax->K[1] = M[1];
    ax->K[2] = M[2];
    ax->K[3] = M[3] - ax->m_mean;
    ax->delta = ax->K[0] * ax->K[0] + M[1] * M[2];
    solve_particular(ax, M, w);
    ax->cache_omega_e = w;
    ax->cache_valid = 1;
    for (int f = 0; f < 4; f++) /* the averaged period's offsets h * fraction with h = T */
        phi_at(ax, T * bank->fractions[f], ax->phi_fixed[f]);
}

/* ------------------------------------------------------------------------ controller -- */

/* encoder_angle: theta_m floored to whole counts, in [0, 2 pi). */
static double encoder_angle(const Bank *bank, double theta_m)
{
    const double turn_angle = 2.0 * PI;
    double mod = fmod(theta_m, turn_angle); /* numpy.mod: the sign of the divisor */
    if (mod != 0.0) {
        if (mod < 0.0) mod += turn_angle;
    } else {
        mod = 0.0;
    }
    const double turn = mod / turn_angle;
    return floor(turn * bank->counts) / bank->counts * 2.0 * PI;
}

/* limit_voltage: |v| <= v_max with d priority; saturated flags per component. */
static void limit_voltage(const double v[2], double v_max, double out[2], int saturated[2])
{
    out[0] = pmsm_clip(v[0], -v_max, v_max);
    const double rest = v_max * v_max - out[0] * out[0];
    const double v_q_max = sqrt(rest > 0.0 ? rest : 0.0);
    out[1] = pmsm_clip(v[1], -v_q_max, v_q_max);
    saturated[0] = fabs(v[0]) > v_max;
    saturated[1] = fabs(v[1]) > v_q_max;
}

/* Sampling at t_k and current_controller: updates the integrators and the prediction, and
 * returns the command for the next period in v_ab_next. */
static void controller(const Bank *bank, Axis *ax, double tau_m_ref, double theta_m, double omega_e,
                       double v_ab_next[2])
{
    const double T = bank->T;
    /* 1. the phase currents sampled at t_k and the encoder reading */
    double i_abc[3], i_ab[2], i_meas[2], u_now[2];
    pmsm_dq_to_abc(ax->i_dq, ax->p * theta_m, i_abc);
    clarke(i_abc, i_ab);
    const double theta_hat = ax->p * encoder_angle(bank, theta_m);
    const double ch = cos(theta_hat), sh = sin(theta_hat);
    park_cs(i_ab, ch, sh, i_meas);
    park_cs(ax->v_ab_cmd, ch, sh, u_now);
    /* 2. delay compensation: the model's prediction for t_k + T, offset-corrected */
    const double xi[5] = {i_meas[0], i_meas[1], u_now[0], u_now[1], omega_e * ax->psi};
    double predicted[5];
    apply_phi(ax->phi_fixed[3], xi, predicted);
    const double i_model[2] = {predicted[0], predicted[1]};
    const double i_fb[2] = {i_model[0] + (i_meas[0] - ax->i_dq_model[0]),
                            i_model[1] + (i_meas[1] - ax->i_dq_model[1])};
    /* 3. feed-forward, PI, limit, anti-windup by integrator tracking */
    const double v_ff[2] = {-omega_e * ax->L_q * i_fb[1], omega_e * (ax->L_d * i_fb[0] + ax->psi)};
    const double i_ref[2] = {0.0, pmsm_clip(tau_m_ref / ax->k_t, -ax->i_max, ax->i_max)};
    double error[2], v_unlimited[2], v_dq[2];
    int saturated[2];
    for (int c = 0; c < 2; c++) {
        error[c] = i_ref[c] - i_fb[c];
        v_unlimited[c] = v_ff[c] + ax->kp[c] * error[c] + ax->integrator[c];
    }
    limit_voltage(v_unlimited, bank->v_max, v_dq, saturated);
    for (int c = 0; c < 2; c++) {
        const double tracked = ax->a[c] * ax->R * i_fb[c] + (1.0 - ax->a[c]) * (v_dq[c] - v_ff[c]);
        ax->integrator[c] = saturated[c] ? tracked : ax->integrator[c] + ax->ki[c] * T * error[c];
    }
    const double theta_next = theta_hat + 1.5 * omega_e * T;
    inverse_park_cs(v_dq, cos(theta_next), sin(theta_next), v_ab_next);
    ax->i_dq_model[0] = i_model[0];
    ax->i_dq_model[1] = i_model[1];
}

/* ------------------------------------------------------------------------ inverter -- */

void pmsm_svpwm_duty(const Bank *bank, const double v_ab[2], double duty[3])
{
    double v_abc[3];
    inverse_clarke(v_ab, v_abc);
    double hi = v_abc[0], lo = v_abc[0];
    for (int x = 1; x < 3; x++) {
        if (v_abc[x] > hi) hi = v_abc[x];
        if (v_abc[x] < lo) lo = v_abc[x];
    }
    const double offset = -0.5 * (hi + lo);
    for (int x = 0; x < 3; x++)
        duty[x] = pmsm_clip(0.5 + (v_abc[x] + offset) / bank->v_dc, 0.0, bank->duty_max);
}

/* segment_boundaries: the 14 sorted switching instants of the period, clipped to [0, T]. */
static void segment_boundaries(const Bank *bank, const double duty[3], double times[14])
{
    const double T = bank->T, td = bank->dead_time;
    times[0] = 0.0;
    times[1] = T;
    for (int x = 0; x < 3; x++) {
        const double t_on = 0.5 * T * (1.0 - duty[x]), t_off = 0.5 * T * (1.0 + duty[x]);
        times[2 + x] = t_on;
        times[5 + x] = t_on + td;
        times[8 + x] = t_off;
        times[11 + x] = t_off + td;
    }
    for (int i = 0; i < 14; i++) times[i] = pmsm_clip(times[i], 0.0, T);
    for (int i = 1; i < 14; i++) { /* insertion sort */
        const double v = times[i];
        int j = i - 1;
        while (j >= 0 && times[j] > v) {
            times[j + 1] = times[j];
            j--;
        }
        times[j + 1] = v;
    }
}

/* leg_states at time t: 1 = phase tied to the plus rail; during dead time the diode set by
 * the sign of the phase current i_abc at the segment's start. */
static void leg_states(const Bank *bank, const double duty[3], double t, const double i_abc[3],
                       double legs[3])
{
    const double T = bank->T, td = bank->dead_time;
    for (int x = 0; x < 3; x++) {
        const double t_on = 0.5 * T * (1.0 - duty[x]), t_off = 0.5 * T * (1.0 + duty[x]);
        const int upper = (t >= t_on + td) && (t < t_off);
        const int lower = (t < t_on) || (t >= t_off + td) || (duty[x] <= 0.0);
        legs[x] = upper ? 1.0 : (lower ? 0.0 : (i_abc[x] < 0.0 ? 1.0 : 0.0));
    }
}

/* ------------------------------------------------------------------------ the period -- */

/* _integrate_period and _period_outputs: the segments [times[j], times[j+1]) in order, each
 * with its Gauss nodes (period means) and its end. v_ab != NULL: the averaged inverter's
 * stationary-frame voltage held over the period (times = {0, T}); NULL: switching. */
static void integrate_period(const Bank *bank, Axis *ax, double theta_e0, double omega_e,
                             const double *times, int m, const double *v_ab, const double duty[3],
                             PeriodOut *out)
{
    const double T = bank->T, v_dc = bank->v_dc;
    const double saliency = ax->L_d - ax->L_q;
    double xi[5] = {ax->i_dq[0], ax->i_dq[1], 0.0, 0.0, omega_e * ax->psi};
    double s_tau = 0, s_id = 0, s_iq = 0, s_vd = 0, s_vq = 0, s_pe = 0, s_pcu = 0;
    double t_end = T;
    for (int j = 0; j < m; j++) {
        const double h = times[j + 1] - times[j];
        t_end = times[j] + h * 1.0;
        if (h == 0.0) continue; /* exp(A 0) = I, weight 0: nothing happens */
        const double theta_start = theta_e0 + omega_e * times[j];
        const double c = cos(theta_start), s = sin(theta_start);
        double v_seg[2];
        if (v_ab) {
            v_seg[0] = v_ab[0];
            v_seg[1] = v_ab[1];
        } else {
            double i_ab[2], i_abc[3], legs[3], v_legs[3];
            inverse_park_cs(xi, c, s, i_ab);
            inverse_clarke(i_ab, i_abc);
            leg_states(bank, duty, times[j] + 0.5 * h, i_abc, legs);
            for (int x = 0; x < 3; x++) v_legs[x] = legs[x] * v_dc;
            clarke(v_legs, v_seg);
        }
        double u[2];
        park_cs(v_seg, c, s, u);
        xi[2] = u[0];
        xi[3] = u[1];
        double node[4][5];
        if (v_ab) {
            for (int f = 0; f < 4; f++) apply_phi(ax->phi_fixed[f], xi, node[f]);
        } else {
            /* the nodes c_1 h, h/2, c_3 h and the end h are reached by steps c_1 h, d h, d h,
             * c_1 h with d = sqrt(0.6)/2 = 1/2 - c_1: two transition matrices per segment */
            double phi_edge[PMSM_PHI], phi_inner[PMSM_PHI];
            phi_at(ax, h * bank->gl_nodes[0], phi_edge);
            phi_at(ax, h * bank->gl_half, phi_inner);
            apply_phi(phi_edge, xi, node[0]);
            apply_phi(phi_inner, node[0], node[1]);
            apply_phi(phi_inner, node[1], node[2]);
            apply_phi(phi_edge, node[2], node[3]);
        }
        for (int f = 0; f < 3; f++) {
            const double w = h * bank->gl_weights[f] / T;
            const double i_d = node[f][0], i_q = node[f][1], v_d = node[f][2], v_q = node[f][3];
            s_tau += w * (1.5 * ax->p * (ax->psi * i_q + saliency * i_d * i_q));
            s_id += w * i_d;
            s_iq += w * i_q;
            s_vd += w * v_d;
            s_vq += w * v_q;
            s_pe += w * (1.5 * (v_d * i_d + v_q * i_q));
            s_pcu += w * (1.5 * ax->R * (i_d * i_d + i_q * i_q));
        }
        memcpy(xi, node[3], sizeof xi);
    }
    out->tau_m = s_tau;
    out->i_d = s_id;
    out->i_q = s_iq;
    out->v_d = s_vd;
    out->v_q = s_vq;
    out->p_elec = s_pe;
    out->p_cu = s_pcu;
    pmsm_dq_to_abc(xi, theta_e0 + omega_e * t_end, out->i_abc);
    ax->i_dq[0] = xi[0];
    ax->i_dq[1] = xi[1];
}

void pmsm_period(Bank *bank, int k, double tau_m_ref, double theta_m, double omega_m,
                 PeriodOut *out)
{
    Axis *ax = &bank->axis[k];
    const double omega_e = ax->p * omega_m, theta_e = ax->p * theta_m;
    ensure_cache(bank, ax, omega_e);
    double v_ab_next[2];
    controller(bank, ax, tau_m_ref, theta_m, omega_e, v_ab_next);
    /* the inverter applies the previous command while the motor runs through the period */
    pmsm_svpwm_duty(bank, ax->v_ab_cmd, out->duty);
    if (bank->fidelity == PMSM_AVERAGED) {
        const double times[2] = {0.0, bank->T};
        integrate_period(bank, ax, theta_e, omega_e, times, 1, ax->v_ab_cmd, out->duty, out);
    } else {
        double times[14];
        segment_boundaries(bank, out->duty, times);
        integrate_period(bank, ax, theta_e, omega_e, times, 13, NULL, out->duty, out);
    }
    ax->v_ab_cmd[0] = v_ab_next[0];
    ax->v_ab_cmd[1] = v_ab_next[1];
}

void pmsm_ideal_period(const Bank *bank, int k, double tau_m_ref, double theta_m, double omega_m,
                       PeriodOut *out)
{
    const Axis *ax = &bank->axis[k];
    const double T = bank->T;
    const double omega_e = ax->p * omega_m, theta_e = ax->p * theta_m;
    const double tau_m = pmsm_clip(tau_m_ref, -ax->tau_peak, ax->tau_peak);
    const double i_dq[2] = {0.0, tau_m / ax->k_t};
    const double v_dq[2] = {-omega_e * ax->L_q * i_dq[1], omega_e * ax->psi};
    out->tau_m = tau_m;
    out->i_d = 0.0;
    out->i_q = i_dq[1];
    out->v_d = v_dq[0];
    out->v_q = v_dq[1];
    out->p_elec = tau_m * omega_m;
    out->p_cu = 0.0;
    pmsm_dq_to_abc(i_dq, theta_e + omega_e * T, out->i_abc);
    const double theta_mid = theta_e + 0.5 * omega_e * T;
    double v_ab[2];
    inverse_park_cs(v_dq, cos(theta_mid), sin(theta_mid), v_ab);
    pmsm_svpwm_duty(bank, v_ab, out->duty);
}
