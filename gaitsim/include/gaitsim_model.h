/* gaitsim_model.h: the C interface every generated model exports (hand-written, stable).
 *
 * A model is a table of sizes and kernels. modelgen emits one `const gs_model <name>_model` per
 * model; the integrator (C) and the Cython face (gaitsim/_kernels.pyx) call models only through it,
 * so a new model variant needs no new wrapper code. All arrays are caller-owned, C-contiguous
 * doubles; kernels never keep a pointer, allocate or touch global state (thread-safe).
 */
#ifndef GAITSIM_MODEL_H
#define GAITSIM_MODEL_H

#define GS_MODEL_ABI 2

typedef struct gs_model {
    int abi;       /* GS_MODEL_ABI at generation time */
    const char *name;
    int nq;        /* generalized coordinates; the state is x = [q, u] with u = q' */
    int nx;        /* 2 * nq */
    int ninput;    /* joint torques, then per contact fx, fy, mz */
    int nparam;
    int ncontact;
    int npoint;
    int nkin;      /* values per contact in contact_kinematics */
    /* M(q) (nq*nq, row-major) and f(q, u, inputs) with M u' = f. */
    void (*dynamics)(const double *x, const double *inputs, const double *p, double *mass_matrix,
                     double *forcing);
    /* x' = [u, M^-1 f]. Returns 0, or the 1-based pivot where M is not positive definite. */
    int (*rhs)(double t, const double *x, const double *inputs, const double *p, double *xdot);
    /* Per contact: centre x, y, vx, vy; angle and angular rate of the carrying segment. */
    void (*contact_kinematics)(const double *x, const double *p, double *kinematics);
    /* Per contact, rows x, y, rotation of nq entries each: [vx, vy, omega] = J u. */
    void (*contact_jacobian)(const double *x, const double *p, double *jacobian);
    /* Kinetic and gravitational potential energy (zero at y = 0). */
    void (*energy)(const double *x, const double *p, double *energy);
    /* Named points (x, y pairs); coordinates only. */
    void (*points)(const double *x, const double *p, double *points);
    /* Names, units, default ratios of every layout, as a JSON document. */
    const char *(*metadata)(void);
    /* The analytic Jacobian's pieces (ABI 2): d(f - M a)/dx (nq x nx) at accelerations a, with df/d
     * inputs (nq x ninput); d(contact kinematics)/dx (ncontact * nkin rows of nx); d(points)/dq. */
    void (*dynamics_jacobian)(const double *x, const double *inputs, const double *accel, const double *p,
                              double *residual_x, double *forcing_inputs);
    void (*contact_kinematics_jacobian)(const double *x, const double *p, double *jacobian);
    /* d(points)/dq: 2 * npoint rows (x, y per point) of nq. */
    void (*points_jacobian)(const double *x, const double *p, double *jacobian);
} gs_model;

#endif
