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
    /* Cholesky of the SPD block M_ff (nf is small: the toe has one row). */
    for (int j = 0; j < nf; ++j) {
        double diag = a[j * nf + j];
        for (int k = 0; k < j; ++k)
            diag -= a[j * nf + k] * a[j * nf + k];
        if (!(diag > 0.0))
            return j + 1;
        diag = sqrt(diag);
        a[j * nf + j] = diag;
        for (int i = j + 1; i < nf; ++i) {
            double v = a[i * nf + j];
            for (int k = 0; k < j; ++k)
                v -= a[i * nf + k] * a[j * nf + k];
            a[i * nf + j] = v / diag;
        }
    }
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
