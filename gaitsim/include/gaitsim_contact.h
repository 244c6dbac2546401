/* gaitsim_contact.h: foot-ground contact laws and the contact-augmented system (hand-written).
 *
 * Conventions (shared/DESIGN.md sections 3-4): the ground is y = 0; penetration d > 0 into it, its
 * rate positive while compressing. Forces are those of the ground on the body. Each law is written
 * once here and called by the system right-hand side; tests compare each against numpy.
 */
#ifndef GAITSIM_CONTACT_H
#define GAITSIM_CONTACT_H

#include "gaitsim_model.h"

#define GS_MAX_CONTACTS 16
#define GS_MAX_INPUTS 128
#define GS_MAX_Q 64

enum gs_normal_law { GS_IMPACT = 0, GS_VOLUMETRIC = 1 };
enum gs_friction_law { GS_NO_FRICTION = 0, GS_COULOMB = 1, GS_BRISTLE = 2 };

/* Adams STEP: h0 for x <= x0, h1 for x >= x1, cubic (zero slope at both ends) between. */
double gs_step(double x, double x0, double h0, double x1, double h1);

/* Adams IMPACT: f = max(0, k d^e + STEP(d, 0, 0, d_max, c_max) ddot) for d > 0, else 0. */
double gs_impact_force(double d, double ddot, double k, double e, double c_max, double d_max);

/* Adams contact friction coefficient with its sign: F_t = mu(v) F_n opposes the slip v. */
double gs_coulomb_mu(double v, double mu_s, double mu_d, double v_s, double v_d);

/* A sphere of radius R penetrating d (0 <= d <= 2R) into a plane (Gonthier 2004). */
typedef struct gs_cap {
    double volume;          /* m^3: pi d^2 (3R - d) / 3 */
    double centroid_depth;  /* m below the surface: d (4R - d) / (4 (3R - d)) */
    double area;            /* m^2 of the contact disk: pi (2 R d - d^2) */
    double second_moment;   /* m^5: integral of x^2 dV = pi d^3 (20R^2 - 15Rd + 3d^2) / 60 */
} gs_cap;
gs_cap gs_sphere_cap(double R, double d);

/* Volumetric normal force (Gonthier 2004): f_n = max(0, k_v V(d) (1 + a ddot)); zero when d <= 0.
 * k_v in N/m^3, a in s/m, ddot the penetration rate (positive compressing). */
double gs_volumetric_force(double R, double d, double ddot, double k_v, double a);
/* The damping of a contact at penetration rate ddot: a compressing, a (1 + restitution_excess)
 * recovering (continuous: the damping term vanishes at ddot = 0). */
double gs_volumetric_damping(double ddot, double a, double restitution_excess);

/* Elasto-plastic bristle friction (Dupont et al. 2002), per unit normal force.
 * z: bristle deflection (m); v: slip velocity. Steady-state friction coefficient
 * f_ss(v) = mu_d + (mu_s - mu_d) exp(-(v / v_stribeck)^2), steady deflection z_ss = f_ss / sigma0.
 * Below the breakaway deflection z_ba = beta mu_d / sigma0 the bristle is a pure spring (alpha = 0),
 * which gives true stiction; between z_ba and z_ss alpha rises smoothly to 1 (LuGre).
 *   dz/dt = v (1 - alpha(z, v) |z| / z_ss)   (alpha = 0 when z and v have opposite signs)
 *   mu    = -(sigma0 z + sigma1 exp(-(v / v_stribeck)^2) dz/dt) - sigma2 v   so F_t = mu F_n
 * (the bristle damping fades with slip speed, else it alone would exceed static friction at onset). */
typedef struct gs_bristle {
    double mu_s, mu_d, v_stribeck;  /* -, -, m/s */
    double sigma0;                  /* 1/m: tangential stiffness per newton of normal force */
    double sigma1;                  /* s/m: bristle damping per newton of normal force */
    double sigma2;                  /* s/m: viscous friction per newton of normal force */
    double beta;                    /* z_ba / (mu_d / sigma0), 0 < beta < 1 */
    double tau_release;             /* s: out of contact, z relaxes to 0 with this time constant */
} gs_bristle;
double gs_bristle_zdot(const gs_bristle *b, double z, double v);
double gs_bristle_mu(const gs_bristle *b, double z, double v, double zdot);
/* 0, or 1 if a parameter is not finite or out of its range (mu_d, v_stribeck, sigma0, tau_release
 * > 0; mu_s, sigma1, sigma2 >= 0; 0 < beta < 1). */
int gs_bristle_check(const gs_bristle *b);
/* The deflection along a prescribed slip history: backward Euler on a grid of at most h_max,
 * slip and normal force linear between the n samples at times t; z[0] = z0. Unloaded (fn <= 0),
 * z relaxes with tau_release. For driven feet, whose motion is recorded, not simulated.
 * Returns 0, or one of the codes below with z all NaN (nothing computed). */
#define GS_BRISTLE_MAX_SUBSTEPS 1e7  /* about a second of work; a stance at 1 ms needs under 1e3 */
enum gs_bristle_status {
    GS_BRISTLE_BAD_SIZE = 1,            /* n < 1, or h_max not finite and positive */
    GS_BRISTLE_BAD_PARAMETERS = 2,      /* gs_bristle_check failed */
    GS_BRISTLE_BAD_TIMES = 3,           /* t not finite or not strictly increasing */
    GS_BRISTLE_NONFINITE = 4,           /* slip, fn or z0 not finite */
    GS_BRISTLE_TOO_MANY_SUBSTEPS = 5,   /* the span over h_max exceeds GS_BRISTLE_MAX_SUBSTEPS */
};
int gs_bristle_along(const gs_bristle *b, int n, const double *t, const double *slip, const double *fn,
                     double z0, double h_max, double *z);

typedef struct gs_contact {
    int normal;            /* enum gs_normal_law */
    int friction;          /* enum gs_friction_law */
    double radius;         /* m (from the model parameters) */
    double k, e, c_max, d_max;          /* IMPACT: N/m^e, -, N s/m, m */
    double k_v, a;                      /* volumetric: N/m^3, s/m */
    /* Volumetric options, all zero for Gonthier's law as written (a zeroed struct is that law):
     * restitution_excess: the damping while the penetration recovers is a (1 + restitution_excess)
     *   (soft tissue loses more, or less, energy on the way back than on the way in);
     * rolling_arm: a rolling-resistance moment -rolling_arm fn tanh(omega / rolling_rate) about the
     *   sphere's centre, the normal force's point shifted rolling_arm ahead in the rolling direction
     *   (the hysteresis of a soft layer; m), on top of the damping's own -k_v a J omega. */
    double restitution_excess, rolling_arm, rolling_rate;
    double mu_s, mu_d, v_s, v_d;        /* Coulomb: -, -, m/s (stiction), m/s (sliding) */
    gs_bristle bristle;
    int z_index;           /* bristle state index after the model state, or -1 */
    int input_fx;          /* model input index of this contact's fx (fy, mz follow) */
} gs_contact;

/* The model plus contact laws and passive joints: y = [x (model state), z (bristle states)]. */
typedef struct gs_system {
    const gs_model *model;
    const double *params;          /* model parameters, nparam */
    const double *inputs;          /* constant inputs: joint torques, and external loads at the spheres,
                                      to which the contact forces are added */
    int ncontact;
    gs_contact contact[GS_MAX_CONTACTS];
    int nz;                        /* bristle states */
    int joint_input[GS_MAX_Q];     /* per coordinate: the input index of its joint torque, or -1 */
    double joint_stiffness;        /* N m/rad, passive spring towards joint_rest (0: none) */
    double joint_damping;          /* N m s/rad */
    double joint_rest[GS_MAX_Q];
} gs_system;

/* Per contact, GS_NCONTACT_OUT values: */
#define GS_NCONTACT_OUT 8  /* penetration, penetration rate, normal force, tangential force, fx, fy, mz, slip */

/* The model inputs at y = [x, z]: the constant inputs plus contact loads and passive joint torques;
 * the bristle rates go to zdot. */
void gs_system_inputs(const gs_system *s, const double *y, double *inputs, double *zdot);
/* Returns 0, or the model's status (mass matrix not positive definite). */
int gs_system_rhs(const gs_system *s, double t, const double *y, double *ydot);
/* The analytic Jacobian (ld: the row length of the outputs, >= nx + nz): d inputs/dy (ninput rows)
 * and d zdot/dy (nz rows), each law differentiated beside its definition in contact.c. */
void gs_system_inputs_jacobian(const gs_system *s, const double *y, int ld, double *dinputs, double *dzdot);
/* The rows of du'/dy (nq rows of ld) from M u' = f(y, inputs(y)) at accelerations accel = u':
 * M^-1 (d(f - M a)/dy + df/d inputs . dinputs), dinputs being d inputs/dy (ninput rows of ld).
 * Returns 0, or the 1-based pivot where M is not positive definite. */
int gs_accel_jacobian(const gs_model *m, const double *params, const double *y, const double *inputs,
                      const double *accel, const double *dinputs, int ld, double *rows);
/* dy'/dy of gs_system_rhs (ny x ny, row-major, ny = nx + nz) at y with y' = ydot. */
int gs_system_jacobian(const gs_system *s, double t, const double *y, const double *ydot, double *J);
/* Contact outputs (GS_NCONTACT_OUT per contact) at state y. */
void gs_system_contact_outputs(const gs_system *s, const double *y, double *out);
/* Event functions: per contact, the height of the sphere's lowest point above the floor (m). */
void gs_system_clearance(const gs_system *s, const double *y, double *g);

/* A driven system: some coordinates follow a sampled history (a driven foot's hindfoot follows a
 * recording), the others are integrated (its toe). Its state is y = [q_free, u_free, z]. The
 * prescribed coordinates, rates and accelerations are interpolated linearly between the samples
 * (sample them finely: 1 ms) and held beyond the ends; the free accelerations solve the free rows
 * of M u' = f with the prescribed accelerations moved to the right-hand side. */
typedef struct gs_driven {
    const gs_system *system;
    int nfree;
    int free_q[GS_MAX_Q];          /* indices of the integrated coordinates */
    int nsample;                   /* >= 2 */
    const double *t;               /* nsample increasing times */
    const double *q, *u, *a;       /* nsample x nq each (row-major); the free columns are ignored */
} gs_driven;
/* Returns 0, or the 1-based pivot where M_ff is not positive definite. */
int gs_driven_rhs(const gs_driven *d, double t, const double *y, double *ydot);
void gs_driven_clearance(const gs_driven *d, double t, const double *y, double *g);
/* The full system state [x, z] (nx + nz) at time t. */
void gs_driven_full_state(const gs_driven *d, double t, const double *y, double *full);

#endif
