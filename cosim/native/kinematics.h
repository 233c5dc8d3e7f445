/* The compiled kinematics of cosim/native/kinematics.c (direct kinematics, Eqs. 1-2, and the
 * closed-form inverse kinematics of the PUMA-type arm), for C and C++ callers: the Python
 * binding cosim/kinematics_compiled.py (its _Arm mirrors cosim_arm) and the controller unit
 * (fmu_sources/controller). Angles in rad, lengths in m, matrices row-major. */
#ifndef COSIM_KINEMATICS_H
#define COSIM_KINEMATICS_H

#ifdef __cplusplus
extern "C" {
#endif

#define COSIM_NJ 6
#define COSIM_IK_MAX_SOLUTIONS 8
#define COSIM_IK_FITS_MASK 0xff /* flags bits 0..5: joint j+1 has no angle within its limits */

/* One arm: the per-row constants of Eq. 1 (cos/sin alpha[i-1], a[i-1], -sin(alpha) d_i,
 * cos(alpha) d_i, the joint offsets), the joint limits and the lengths the closed form needs
 * (cosim.kinematics._ArmGeometry). */
typedef struct {
    double cos_alpha[COSIM_NJ], sin_alpha[COSIM_NJ], a[COSIM_NJ], y_d[COSIM_NJ], z_d[COSIM_NJ];
    double theta_offset[COSIM_NJ];
    double q_lower[COSIM_NJ], q_upper[COSIM_NJ];
    double a0, d1, a1, a2, d6, d_lat, L, phi;
} cosim_arm;

/* Why an arm has no closed form (cosim_arm_init's results). */
enum {
    COSIM_ARM_OK = 0,
    COSIM_ARM_NOT_PUMA_TWISTS = 1,     /* alpha is not [0, -90, 0, -90, 90, -90] deg (1e-12) */
    COSIM_ARM_NOT_SPHERICAL_WRIST = 2, /* a4, a5 or d5 is not 0 (1e-12 m) */
    COSIM_ARM_NO_UPPER_ARM = 3,        /* a2 is 0 */
};

/* The arm of a modified DH table (alpha, a, d, theta_offset: 6 each) and joint limits
 * (cosim.kinematics_compiled._arm: _dh_constants and _arm_geometry); COSIM_ARM_OK, or why the
 * closed form does not apply (the arm is still filled in). */
int cosim_arm_init(cosim_arm *g, const double *alpha, const double *a, const double *d,
                   const double *theta_offset, const double *q_lower, const double *q_upper);

/* Flange pose 0T6 (16, row-major) at q (6). */
void cosim_fk(const cosim_arm *g, const double *q, double *T);

/* Every closed-form solution of pose T (16) near seed (6): candidate c < n at q[6 c..],
 * branch[c] = 4 shoulder + 2 elbow + wrist (cosim.kinematics.ALL_BRANCHES's order),
 * flags[c] = bits 0..5 joint j+1 fits no limit, bits 8/9/10 shoulder/elbow/wrist singular.
 * Returns n (0: unreachable); q holds up to 8 x 6, branch and flags up to 8. */
int cosim_ik(const cosim_arm *g, const double *T, const double *seed, double *q, int *branch,
             int *flags);

/* The solution within the limits nearest the seed (plain joint distance; ik(...).q): q_best
 * (6); returns its branch, or -1 when there is none. */
int cosim_ik_nearest(const cosim_arm *g, const double *T, const double *seed, double *q_best);

#ifdef __cplusplus
}
#endif

#endif /* COSIM_KINEMATICS_H */
