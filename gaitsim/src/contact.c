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

void gs_bristle_along(const gs_bristle *b, int n, const double *t, const double *slip, const double *fn,
                      double z0, double h_max, double *z)
{
    if (n <= 0)
        return;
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
        fn = gs_volumetric_force(R, d, ddot, c->k_v, c->a);
        if (fn > 0.0)  /* separating fast enough to clip the pressure: no rolling torque either */
            roll = -c->k_v * c->a * cap.second_moment * omega;
    }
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

int gs_system_rhs(const gs_system *s, double t, const double *y, double *ydot)
{
    const gs_model *m = s->model;
    double out[GS_MAX_CONTACTS * GS_NCONTACT_OUT], inputs[GS_MAX_INPUTS];
    memcpy(inputs, s->inputs, sizeof(double) * m->ninput);
    all_contacts(s, y, out, ydot + m->nx);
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
    return m->rhs(t, y, inputs, s->params, ydot);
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
