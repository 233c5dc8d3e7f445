/* Compiled rigid-body dynamics of the 6R modified-DH chain (cosim.dynamics.compiled).
 * Joint vectors are double[6] in rad, rad/s, rad/s^2, N*m; matrices row-major double[36]. */
#ifndef COSIM_DYNAMICS_H
#define COSIM_DYNAMICS_H

#define NJ 6

/* the chain's constants, filled from Python (cosim.dynamics.compiled._Model) */
typedef struct {
    double cos_alpha[NJ], sin_alpha[NJ], theta_offset[NJ];
    double r_prev[NJ][3];        /* i-1 r_{i-1,i}: origin of frame i in frame i-1, m */
    double mass[NJ];             /* kg */
    double com[NJ][3];           /* m, link frame */
    double inertia[NJ][3][3];    /* kg m^2 about the CoM, link-frame axes */
    double armature[NJ];         /* B_m = J_m n^2 (zeros when off), kg m^2 */
    double base_acceleration[3]; /* a_0 = -gamma (Eq. 17), m/s^2 */
} cosim_model;

enum { COSIM_NEWTON_EULER = 0, COSIM_LAGRANGE = 1 };

/* M (with armature) and bias = c + g by the chosen method */
void cosim_terms(const cosim_model *m, int method, const double *q, const double *qd, double *M,
                 double *bias);
/* the generated closed form (lagrange_symbolic.py): M without armature, bias = c + g */
void el_terms(const double *q, const double *qd, double *M, double *bias);
/* Newton-Euler (Eqs. 17-21): tau = M qdd + c + g (without armature) for a base acceleration
 * a0; links before `first` must be at rest (zero qd, qdd and a0 up to them) */
void ne_rnea(const cosim_model *m, const double R[NJ][3][3], const double *qd, const double *qdd,
             const double *a0, int with_velocity, int first, double *tau);
void ne_rotations(const cosim_model *m, const double *q, double R[NJ][3][3]);

#endif
