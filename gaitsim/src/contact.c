/* contact.c: contact laws (shared/DESIGN.md section 4) and the contact-augmented right-hand side. */
#include <math.h>
#include <string.h>

#include "gaitsim_contact.h"

double gs_step(double x, double x0, double h0, double x1, double h1)
{
    if (x <= x0)
        return h0;
    if (x >= x1)
        return h1;
    double d = (x - x0) / (x1 - x0);
    return h0 + (h1 - h0) * d * d * (3.0 - 2.0 * d);
}

double gs_impact_force(double d, double ddot, double k, double e, double c_max, double d_max)
{
    if (d <= 0.0)
        return 0.0;
    double f = k * pow(d, e) + gs_step(d, 0.0, 0.0, d_max, c_max) * ddot;
    return f > 0.0 ? f : 0.0;  /* never tensile ("sticky") */
}

double gs_coulomb_mu(double v, double mu_s, double mu_d, double v_s, double v_d)
{
    double speed = fabs(v);
    if (speed <= v_s)
        return gs_step(v, -v_s, mu_s, v_s, -mu_s);  /* mu(0) = 0: no true stiction */
    if (speed < v_d)
        return -copysign(gs_step(speed, v_s, mu_s, v_d, mu_d), v);
    return -copysign(mu_d, v);
}

gs_cap gs_sphere_cap(double R, double d)
{
    gs_cap c = {0.0, 0.0, 0.0, 0.0};
    if (d <= 0.0)
        return c;
    if (d > 2.0 * R)
        d = 2.0 * R;
    c.volume = M_PI * d * d * (3.0 * R - d) / 3.0;
    c.centroid_depth = d * (4.0 * R - d) / (4.0 * (3.0 * R - d));
    c.area = M_PI * (2.0 * R * d - d * d);
    c.second_moment = M_PI * d * d * d * (20.0 * R * R - 15.0 * R * d + 3.0 * d * d) / 60.0;
    return c;
}

double gs_volumetric_force(double R, double d, double ddot, double k_v, double a)
{
    if (d <= 0.0)
        return 0.0;
    double fn = k_v * gs_sphere_cap(R, d).volume * (1.0 + a * ddot);
    return fn > 0.0 ? fn : 0.0;
}

double gs_volumetric_damping(double ddot, double a, double restitution_excess)
{
    return ddot < 0.0 ? a * (1.0 + restitution_excess) : a;
}

static double bristle_steady(const gs_bristle *b, double v)
{
    double r = v / b->v_stribeck;
    return b->mu_d + (b->mu_s - b->mu_d) * exp(-r * r);
}

double gs_bristle_zdot(const gs_bristle *b, double z, double v)
{
    double z_ss = bristle_steady(b, v) / b->sigma0;
    double z_ba = b->beta * b->mu_d / b->sigma0;
    double alpha = 0.0;
    if (z * v > 0.0) {  /* loading in the direction of slip; unloading is elastic (alpha = 0) */
        double a = fabs(z);
        if (a >= z_ss)
            alpha = 1.0;
        else if (a > z_ba)
            alpha = 0.5 * sin(M_PI * (a - 0.5 * (z_ss + z_ba)) / (z_ss - z_ba)) + 0.5;
    }
    return v * (1.0 - alpha * fabs(z) / z_ss);
}

double gs_bristle_mu(const gs_bristle *b, double z, double v, double zdot)
{
    /* Bristle damping fades above the Stribeck velocity: undamped at onset, sigma1 zdot = sigma1 v
       would exceed static friction for any brisk slip (Olsson et al. 1998, velocity-dependent sigma1). */
    double r = v / b->v_stribeck;
    return -(b->sigma0 * z + b->sigma1 * exp(-r * r) * zdot) - b->sigma2 * v;
}

int gs_bristle_check(const gs_bristle *b)
{
    const double v[] = {b->mu_s, b->mu_d, b->v_stribeck, b->sigma0, b->sigma1, b->sigma2, b->beta, b->tau_release};
    for (size_t i = 0; i < sizeof v / sizeof v[0]; ++i)
        if (!isfinite(v[i]))
            return 1;
    if (!(b->mu_d > 0.0 && b->mu_s >= 0.0 && b->v_stribeck > 0.0 && b->sigma0 > 0.0 && b->sigma1 >= 0.0 &&
          b->sigma2 >= 0.0 && b->beta > 0.0 && b->beta < 1.0 && b->tau_release > 0.0))
        return 1;
    return 0;
}

int gs_bristle_along(const gs_bristle *b, int n, const double *t, const double *slip, const double *fn,
                     double z0, double h_max, double *z)
{
    if (n <= 0)
        return GS_BRISTLE_BAD_SIZE;
    for (int i = 0; i < n; ++i)
        z[i] = NAN;
    if (!(isfinite(h_max) && h_max > 0.0))
        return GS_BRISTLE_BAD_SIZE;
    if (gs_bristle_check(b))
        return GS_BRISTLE_BAD_PARAMETERS;
    if (!isfinite(z0))
        return GS_BRISTLE_NONFINITE;
    double substeps = 0.0;  /* counted first: a tiny h_max once overflowed the int count and returned zeros */
    for (int i = 0; i < n; ++i) {
        if (!isfinite(t[i]) || (i > 0 && !(t[i] > t[i - 1])))
            return GS_BRISTLE_BAD_TIMES;
        if (!isfinite(slip[i]) || !isfinite(fn[i]))
            return GS_BRISTLE_NONFINITE;
        if (i > 0)
            substeps += fmax(1.0, ceil((t[i] - t[i - 1]) / h_max));
    }
    if (substeps > GS_BRISTLE_MAX_SUBSTEPS)
        return GS_BRISTLE_TOO_MANY_SUBSTEPS;
    z[0] = z0;
    for (int i = 1; i < n; ++i) {
        double span = t[i] - t[i - 1];
        int sub = span > h_max ? (int)ceil(span / h_max) : 1;
        double h = span / sub, zc = z[i - 1];
        for (int k = 1; k <= sub; ++k) {
            double w = (double)k / sub;
            double v = (1 - w) * slip[i - 1] + w * slip[i];
            if ((1 - w) * fn[i - 1] + w * fn[i] <= 0.0) {
                zc /= 1.0 + h / b->tau_release;  /* backward Euler of z' = -z / tau */
                continue;
            }
            double znew = zc;  /* backward Euler: Newton on g(z) = z - zc - h zdot(z) */
            for (int it = 0; it < 20; ++it) {
                double dz = 1e-9 + 1e-6 * fabs(znew);
                double g = znew - zc - h * gs_bristle_zdot(b, znew, v);
                double dg = 1.0 - h * (gs_bristle_zdot(b, znew + dz, v) - gs_bristle_zdot(b, znew, v)) / dz;
                double step = g / dg;
                znew -= step;
                if (fabs(step) < 1e-15 + 1e-12 * fabs(znew))
                    break;
            }
            zc = znew;
        }
        z[i] = zc;
    }
    return 0;
}

/* Forces of one contact. kin: x, y, vx, vy, segment angle, angular rate (model order). */
static void contact_forces(const gs_contact *c, const double *kin, double z, double *out, double *zdot)
{
    const double R = c->radius, py = kin[1], vx = kin[2], vy = kin[3], omega = kin[5];
    const double d = R - py, ddot = -vy;
    double fn = 0.0, lever, roll = 0.0;  /* lever: depth of the force point below the centre */
    if (c->normal == GS_IMPACT) {
        fn = gs_impact_force(d, ddot, c->k, c->e, c->c_max, c->d_max);
        lever = R;  /* the sphere's lowest point */
    } else {
        gs_cap cap = gs_sphere_cap(R, d);
        lever = (d > 0.0) ? py + cap.centroid_depth : R;  /* the volume's centroid */
        /* v_cn: penetration rate of the body point at the centroid = the centre's, for a sphere */
        const double a = gs_volumetric_damping(ddot, c->a, c->restitution_excess);
        fn = gs_volumetric_force(R, d, ddot, c->k_v, a);
        if (fn > 0.0)  /* separating fast enough to clip the pressure: no rolling torque either */
            roll = -c->k_v * a * cap.second_moment * omega;
    }
    if (c->rolling_arm > 0.0 && fn > 0.0)
        roll -= c->rolling_arm * fn * tanh(omega / c->rolling_rate);
    /* Slip: velocity of the body point at the force point, omega x (0, -lever) = (omega lever, 0). */
    const double slip = vx + omega * lever;
    double mu = 0.0;
    *zdot = 0.0;
    if (c->friction == GS_COULOMB) {
        mu = gs_coulomb_mu(slip, c->mu_s, c->mu_d, c->v_s, c->v_d);
    } else if (c->friction == GS_BRISTLE) {
        if (fn > 0.0) {
            *zdot = gs_bristle_zdot(&c->bristle, z, slip);
            mu = gs_bristle_mu(&c->bristle, z, slip, *zdot);
        } else {
            *zdot = -z / c->bristle.tau_release;
        }
    }
    const double ft = mu * fn;
    out[0] = d;
    out[1] = ddot;
    out[2] = fn;
    out[3] = ft;
    out[4] = ft;                    /* fx */
    out[5] = fn;                    /* fy */
    out[6] = lever * ft + roll;     /* mz about the centre: (0, -lever) x (ft, fn) */
    out[7] = slip;
}

static void all_contacts(const gs_system *s, const double *y, double *out, double *zdot)
{
    const gs_model *m = s->model;
    double kin[GS_MAX_CONTACTS * 6];
    m->contact_kinematics(y, s->params, kin);
    for (int c = 0; c < s->ncontact; ++c) {
        const gs_contact *ct = &s->contact[c];
        double z = ct->z_index >= 0 ? y[m->nx + ct->z_index] : 0.0, zd;
        contact_forces(ct, kin + c * m->nkin, z, out + c * GS_NCONTACT_OUT, &zd);
        if (ct->z_index >= 0)
            zdot[ct->z_index] = zd;
    }
}

/* The model inputs at y: the constant inputs, plus contact loads and passive joint torques; the
 * bristle rates go to zdot. */
void gs_system_inputs(const gs_system *s, const double *y, double *inputs, double *zdot)
{
    const gs_model *m = s->model;
    double out[GS_MAX_CONTACTS * GS_NCONTACT_OUT];
    memcpy(inputs, s->inputs, sizeof(double) * m->ninput);
    all_contacts(s, y, out, zdot);
    for (int c = 0; c < s->ncontact; ++c) {
        const double *o = out + c * GS_NCONTACT_OUT;
        inputs[s->contact[c].input_fx] += o[4];
        inputs[s->contact[c].input_fx + 1] += o[5];
        inputs[s->contact[c].input_fx + 2] += o[6];
    }
    if (s->joint_stiffness != 0.0 || s->joint_damping != 0.0) {
        for (int i = 0; i < m->nq; ++i) {
            int k = s->joint_input[i];
            if (k >= 0)
                inputs[k] -= s->joint_stiffness * (y[i] - s->joint_rest[i]) + s->joint_damping * y[m->nq + i];
        }
    }
}

int gs_system_rhs(const gs_system *s, double t, const double *y, double *ydot)
{
    double inputs[GS_MAX_INPUTS];
    gs_system_inputs(s, y, inputs, ydot + s->model->nx);
    return s->model->rhs(t, y, inputs, s->params, ydot);
}

/* Cholesky of the n x n SPD matrix A in place (lower triangle); 0, or the 1-based failing pivot. */
static int cholesky(int n, double *A)
{
    for (int j = 0; j < n; ++j) {
        double diag = A[j * n + j];
        for (int k = 0; k < j; ++k)
            diag -= A[j * n + k] * A[j * n + k];
        if (!(diag > 0.0))
            return j + 1;
        diag = sqrt(diag);
        A[j * n + j] = diag;
        for (int i = j + 1; i < n; ++i) {
            double v = A[i * n + j];
            for (int k = 0; k < j; ++k)
                v -= A[i * n + k] * A[j * n + k];
            A[i * n + j] = v / diag;
        }
    }
    return 0;
}

/* The full system state at time t: prescribed coordinates interpolated linearly between samples
 * (held at the ends), free ones from y = [q_free, u_free, z]. */
static void driven_state(const gs_driven *d, double t, const double *y, double *full, double *accel)
{
    const gs_model *m = d->system->model;
    const int nq = m->nq, n = d->nsample;
    int lo = 0, hi = n - 1;
    while (hi - lo > 1) {
        int mid = (lo + hi) / 2;
        if (d->t[mid] <= t)
            lo = mid;
        else
            hi = mid;
    }
    double w = (t - d->t[lo]) / (d->t[hi] - d->t[lo]);
    if (w < 0.0)
        w = 0.0;
    if (w > 1.0)
        w = 1.0;
    for (int j = 0; j < nq; ++j) {
        full[j] = (1.0 - w) * d->q[lo * nq + j] + w * d->q[hi * nq + j];
        full[nq + j] = (1.0 - w) * d->u[lo * nq + j] + w * d->u[hi * nq + j];
        accel[j] = (1.0 - w) * d->a[lo * nq + j] + w * d->a[hi * nq + j];
    }
    for (int k = 0; k < d->nfree; ++k) {
        full[d->free_q[k]] = y[k];
        full[nq + d->free_q[k]] = y[d->nfree + k];
    }
    for (int k = 0; k < d->system->nz; ++k)
        full[m->nx + k] = y[2 * d->nfree + k];
}

int gs_driven_rhs(const gs_driven *d, double t, const double *y, double *ydot)
{
    const gs_system *s = d->system;
    const gs_model *m = s->model;
    const int nq = m->nq, nf = d->nfree;
    double full[2 * GS_MAX_Q + GS_MAX_CONTACTS], accel[GS_MAX_Q], inputs[GS_MAX_INPUTS];
    double mass[GS_MAX_Q * GS_MAX_Q], forcing[GS_MAX_Q], zdot[GS_MAX_CONTACTS];
    double a[GS_MAX_Q * GS_MAX_Q], b[GS_MAX_Q];
    driven_state(d, t, y, full, accel);
    gs_system_inputs(s, full, inputs, zdot);
    m->dynamics(full, inputs, s->params, mass, forcing);
    /* Free rows of M u' = f with the prescribed accelerations moved to the right:
     * M_ff u_f' = f_f - sum over prescribed j of M_fj a_j. */
    int is_free[GS_MAX_Q] = {0};
    for (int k = 0; k < nf; ++k)
        is_free[d->free_q[k]] = 1;
    for (int r = 0; r < nf; ++r) {
        const int i = d->free_q[r];
        b[r] = forcing[i];
        for (int j = 0; j < nq; ++j)
            if (!is_free[j])
                b[r] -= mass[i * nq + j] * accel[j];
        for (int c = 0; c < nf; ++c)
            a[r * nf + c] = mass[i * nq + d->free_q[c]];
    }
    const int bad = cholesky(nf, a);  /* of the SPD block M_ff (nf is small: the toe has one row) */
    if (bad)
        return bad;
    for (int i = 0; i < nf; ++i) {
        for (int k = 0; k < i; ++k)
            b[i] -= a[i * nf + k] * b[k];
        b[i] /= a[i * nf + i];
    }
    for (int i = nf - 1; i >= 0; --i) {
        for (int k = i + 1; k < nf; ++k)
            b[i] -= a[k * nf + i] * b[k];
        b[i] /= a[i * nf + i];
    }
    for (int k = 0; k < nf; ++k) {
        ydot[k] = y[nf + k];
        ydot[nf + k] = b[k];
    }
    for (int k = 0; k < s->nz; ++k)
        ydot[2 * nf + k] = zdot[k];
    return 0;
}

void gs_driven_clearance(const gs_driven *d, double t, const double *y, double *g)
{
    double full[2 * GS_MAX_Q + GS_MAX_CONTACTS], accel[GS_MAX_Q];
    driven_state(d, t, y, full, accel);
    gs_system_clearance(d->system, full, g);
}

void gs_driven_full_state(const gs_driven *d, double t, const double *y, double *full)
{
    double accel[GS_MAX_Q];
    driven_state(d, t, y, full, accel);
}

void gs_system_contact_outputs(const gs_system *s, const double *y, double *out)
{
    double zdot[GS_MAX_CONTACTS];
    all_contacts(s, y, out, zdot);
}

void gs_system_clearance(const gs_system *s, const double *y, double *g)
{
    double kin[GS_MAX_CONTACTS * 6];
    s->model->contact_kinematics(y, s->params, kin);
    for (int c = 0; c < s->ncontact; ++c)
        g[c] = kin[c * s->model->nkin + 1] - s->contact[c].radius;
}

/* ---- The analytic Jacobian (issue 11): each law differentiated beside its definition above. ---- */

/* d STEP / dx. */
static double step_slope(double x, double x0, double h0, double x1, double h1)
{
    if (x <= x0 || x >= x1)
        return 0.0;
    const double d = (x - x0) / (x1 - x0);
    return (h1 - h0) * 6.0 * d * (1.0 - d) / (x1 - x0);
}

/* d mu / d v of gs_coulomb_mu. */
static double coulomb_slope(double v, double mu_s, double mu_d, double v_s, double v_d)
{
    const double speed = fabs(v);
    if (speed <= v_s)
        return step_slope(v, -v_s, mu_s, v_s, -mu_s);
    if (speed < v_d)
        return -step_slope(speed, v_s, mu_s, v_d, mu_d);  /* -sign(v) d/d|v| times d|v|/dv = sign(v) */
    return 0.0;
}

/* gs_bristle_zdot and its partial derivatives by z and v. */
static double bristle_zdot_slopes(const gs_bristle *b, double z, double v, double *dz, double *dv)
{
    const double r = v / b->v_stribeck, e = exp(-r * r);
    const double z_ss = (b->mu_d + (b->mu_s - b->mu_d) * e) / b->sigma0;
    const double dz_ss = (b->mu_s - b->mu_d) * e * (-2.0 * r / b->v_stribeck) / b->sigma0;  /* d z_ss / dv */
    const double z_ba = b->beta * b->mu_d / b->sigma0, a = fabs(z);
    double alpha = 0.0, da = 0.0, dss = 0.0;  /* alpha and its slopes by |z| and by z_ss */
    if (z * v > 0.0) {
        if (a >= z_ss) {
            alpha = 1.0;
        } else if (a > z_ba) {
            const double w = z_ss - z_ba, th = M_PI * (a - 0.5 * (z_ss + z_ba)) / w;
            alpha = 0.5 * sin(th) + 0.5;
            da = 0.5 * cos(th) * M_PI / w;
            dss = 0.5 * cos(th) * (-M_PI * (0.5 * w + a - 0.5 * (z_ss + z_ba)) / (w * w));
        }
    }
    const double g = alpha * a / z_ss;
    const double dg_da = (da * a + alpha) / z_ss, dg_dss = dss * a / z_ss - alpha * a / (z_ss * z_ss);
    *dz = -v * dg_da * (z > 0.0 ? 1.0 : (z < 0.0 ? -1.0 : 0.0));
    *dv = (1.0 - g) - v * dg_dss * dz_ss;
    return v * (1.0 - g);
}

/* The slopes of one contact's fx, fy, mz and bristle rate by its local variables, in the order
 * LOCAL_* below; the forces themselves are contact_forces'. Where a law switches (touch-down, a
 * clipped pull, the damping's sign change) the slope is one side's: the Newton matrix needs no more. */
enum { LOCAL_Y = 0, LOCAL_VX, LOCAL_VY, LOCAL_OMEGA, LOCAL_Z, NLOCAL };
static const int LOCAL_KIN[NLOCAL - 1] = {1, 2, 3, 5};  /* their places in the contact kinematics */

static void contact_slopes(const gs_contact *c, const double *kin, double z, double dF[3][NLOCAL], double dzdot[NLOCAL])
{
    const double R = c->radius, py = kin[1], vx = kin[2], vy = kin[3], omega = kin[5];
    const double d = R - py, ddot = -vy;
    double fn = 0.0, lever = R, roll = 0.0;
    double dfn[NLOCAL] = {0}, dlever[NLOCAL] = {0}, droll[NLOCAL] = {0};
    if (c->normal == GS_IMPACT) {
        if (d > 0.0) {
            const double damp = gs_step(d, 0.0, 0.0, c->d_max, c->c_max);
            fn = c->k * pow(d, c->e) + damp * ddot;
            if (fn > 0.0) {
                dfn[LOCAL_Y] = -(c->k * c->e * pow(d, c->e - 1.0) + step_slope(d, 0.0, 0.0, c->d_max, c->c_max) * ddot);
                dfn[LOCAL_VY] = -damp;
            } else {
                fn = 0.0;
            }
        }
    } else if (d > 0.0) {
        const double dd = d > 2.0 * R ? 0.0 : 1.0;  /* the cap stops growing past the whole sphere */
        const double dc = d > 2.0 * R ? 2.0 * R : d;
        const gs_cap cap = gs_sphere_cap(R, d);
        const double a = gs_volumetric_damping(ddot, c->a, c->restitution_excess);
        lever = py + cap.centroid_depth;
        const double q = 3.0 * R - dc;
        dlever[LOCAL_Y] = 1.0 - dd * ((4.0 * R - 2.0 * dc) * q + dc * (4.0 * R - dc)) / (4.0 * q * q);
        fn = c->k_v * cap.volume * (1.0 + a * ddot);
        if (fn > 0.0) {
            dfn[LOCAL_Y] = -dd * c->k_v * cap.area * (1.0 + a * ddot);  /* dV/dd is the contact disk's area */
            dfn[LOCAL_VY] = -c->k_v * cap.volume * a;
            roll = -c->k_v * a * cap.second_moment * omega;
            droll[LOCAL_Y] = dd * c->k_v * a * omega * M_PI * dc * dc * (2.0 * R - dc) * (2.0 * R - dc) / 4.0;
            droll[LOCAL_OMEGA] = -c->k_v * a * cap.second_moment;
        } else {
            fn = 0.0;
        }
    }
    if (c->rolling_arm > 0.0 && fn > 0.0) {
        const double th = tanh(omega / c->rolling_rate);
        roll -= c->rolling_arm * fn * th;
        for (int k = 0; k < NLOCAL; ++k)
            droll[k] -= c->rolling_arm * th * dfn[k];
        droll[LOCAL_OMEGA] -= c->rolling_arm * fn * (1.0 - th * th) / c->rolling_rate;
    }
    const double slip = vx + omega * lever;
    double dslip[NLOCAL] = {0};
    dslip[LOCAL_VX] = 1.0;
    dslip[LOCAL_OMEGA] = lever;
    dslip[LOCAL_Y] = omega * dlever[LOCAL_Y];
    double mu = 0.0, dmu[NLOCAL] = {0};
    for (int k = 0; k < NLOCAL; ++k)
        dzdot[k] = 0.0;
    if (c->friction == GS_COULOMB) {
        mu = gs_coulomb_mu(slip, c->mu_s, c->mu_d, c->v_s, c->v_d);
        const double s = coulomb_slope(slip, c->mu_s, c->mu_d, c->v_s, c->v_d);
        for (int k = 0; k < NLOCAL; ++k)
            dmu[k] = s * dslip[k];
    } else if (c->friction == GS_BRISTLE) {
        const gs_bristle *b = &c->bristle;
        if (fn > 0.0) {
            double zd_z, zd_v;
            const double zd = bristle_zdot_slopes(b, z, slip, &zd_z, &zd_v);
            const double r = slip / b->v_stribeck, e = exp(-r * r), de = e * (-2.0 * r / b->v_stribeck);
            mu = gs_bristle_mu(b, z, slip, zd);
            const double mu_v = -b->sigma1 * (de * zd + e * zd_v) - b->sigma2;
            for (int k = 0; k < NLOCAL; ++k) {
                dzdot[k] = zd_v * dslip[k];
                dmu[k] = mu_v * dslip[k];
            }
            dzdot[LOCAL_Z] += zd_z;
            dmu[LOCAL_Z] += -b->sigma0 - b->sigma1 * e * zd_z;
        } else {
            dzdot[LOCAL_Z] = -1.0 / b->tau_release;
        }
    }
    const double ft = mu * fn;
    for (int k = 0; k < NLOCAL; ++k) {
        const double dft = mu * dfn[k] + fn * dmu[k];
        dF[0][k] = dft;
        dF[1][k] = dfn[k];
        dF[2][k] = dlever[k] * ft + lever * dft + droll[k];
    }
}

void gs_system_inputs_jacobian(const gs_system *s, const double *y, int ld, double *dinputs, double *dzdot)
{
    const gs_model *m = s->model;
    const int nq = m->nq, nx = m->nx;
    double kin[GS_MAX_CONTACTS * 6], dkin[m->ncontact * m->nkin * nx + 1];  /* sized to the model: small stack frames */
    memset(dinputs, 0, sizeof(double) * (size_t)m->ninput * ld);
    if (s->nz > 0)
        memset(dzdot, 0, sizeof(double) * (size_t)s->nz * ld);
    m->contact_kinematics(y, s->params, kin);
    m->contact_kinematics_jacobian(y, s->params, dkin);
    for (int c = 0; c < s->ncontact; ++c) {
        const gs_contact *ct = &s->contact[c];
        const double z = ct->z_index >= 0 ? y[nx + ct->z_index] : 0.0;
        double dF[3][NLOCAL], dZ[NLOCAL];
        contact_slopes(ct, kin + c * m->nkin, z, dF, dZ);
        for (int o = 0; o < 4; ++o) {  /* fx, fy, mz, then the bristle rate */
            if (o == 3 && ct->z_index < 0)
                break;
            const double *slope = o < 3 ? dF[o] : dZ;
            double *row = o < 3 ? dinputs + (size_t)(ct->input_fx + o) * ld : dzdot + (size_t)ct->z_index * ld;
            for (int k = 0; k < NLOCAL - 1; ++k) {
                if (slope[k] == 0.0)
                    continue;
                const double *dk = dkin + (size_t)(c * m->nkin + LOCAL_KIN[k]) * nx;
                for (int j = 0; j < nx; ++j)
                    row[j] += slope[k] * dk[j];
            }
            if (ct->z_index >= 0)
                row[nx + ct->z_index] += slope[LOCAL_Z];
        }
    }
    if (s->joint_stiffness != 0.0 || s->joint_damping != 0.0)
        for (int i = 0; i < nq; ++i) {
            const int k = s->joint_input[i];
            if (k >= 0) {
                dinputs[(size_t)k * ld + i] -= s->joint_stiffness;
                dinputs[(size_t)k * ld + nq + i] -= s->joint_damping;
            }
        }
}

int gs_accel_jacobian(const gs_model *m, const double *params, const double *y, const double *inputs,
                      const double *accel, const double *dinputs, int ld, double *rows)
{
    const int nq = m->nq, nx = m->nx, ni = m->ninput;
    double mass[GS_MAX_Q * GS_MAX_Q], forcing[GS_MAX_Q], rx[nq * nx], fin[nq * ni];
    m->dynamics(y, inputs, params, mass, forcing);
    m->dynamics_jacobian(y, inputs, accel, params, rx, fin);
    int moving[GS_MAX_INPUTS];  /* inputs that change with y (an unloaded contact's do not) */
    for (int k = 0; k < ni; ++k) {
        const double *dk = dinputs + (size_t)k * ld;
        int j = 0;
        while (j < ld && dk[j] == 0.0)
            ++j;
        moving[k] = j < ld;
    }
    for (int i = 0; i < nq; ++i) {  /* G = d(f - M a)/dy + df/d inputs d inputs/dy */
        double *g = rows + (size_t)i * ld;
        for (int j = 0; j < ld; ++j)
            g[j] = j < nx ? rx[i * nx + j] : 0.0;
        for (int k = 0; k < ni; ++k) {
            const double b = fin[i * ni + k];
            if (b == 0.0 || !moving[k])
                continue;
            const double *dk = dinputs + (size_t)k * ld;
            for (int j = 0; j < ld; ++j)
                g[j] += b * dk[j];
        }
    }
    int bad = cholesky(nq, mass);  /* then M du'/dy = G: L L^T X = G, a row of X at a time (rows vectorize) */
    if (bad)
        return bad;
    double inv[GS_MAX_Q];
    for (int i = 0; i < nq; ++i)
        inv[i] = 1.0 / mass[i * nq + i];
    for (int i = 0; i < nq; ++i) {
        double *ri = rows + (size_t)i * ld;
        for (int k = 0; k < i; ++k) {
            const double l = mass[i * nq + k], *rk = rows + (size_t)k * ld;
            for (int j = 0; j < ld; ++j)
                ri[j] -= l * rk[j];
        }
        for (int j = 0; j < ld; ++j)
            ri[j] *= inv[i];
    }
    for (int i = nq - 1; i >= 0; --i) {
        double *ri = rows + (size_t)i * ld;
        for (int k = i + 1; k < nq; ++k) {
            const double l = mass[k * nq + i], *rk = rows + (size_t)k * ld;
            for (int j = 0; j < ld; ++j)
                ri[j] -= l * rk[j];
        }
        for (int j = 0; j < ld; ++j)
            ri[j] *= inv[i];
    }
    return 0;
}

int gs_system_jacobian(const gs_system *s, double t, const double *y, const double *ydot, double *J)
{
    (void)t;
    const gs_model *m = s->model;
    const int nq = m->nq, nx = m->nx, ny = nx + s->nz;
    double inputs[GS_MAX_INPUTS], zdot[GS_MAX_CONTACTS], dinputs[m->ninput * ny];
    gs_system_inputs(s, y, inputs, zdot);
    gs_system_inputs_jacobian(s, y, ny, dinputs, J + (size_t)nx * ny);
    memset(J, 0, sizeof(double) * (size_t)nq * ny);
    for (int i = 0; i < nq; ++i)
        J[(size_t)i * ny + nq + i] = 1.0;  /* q' = u */
    return gs_accel_jacobian(m, s->params, y, inputs, ydot + nq, dinputs, ny, J + (size_t)nq * ny);
}
