/* walk.c: the walking controller inside the right-hand side (equations in gaitsim_walk.h). */
#include <math.h>
#include <string.h>

#include "gaitsim_walk.h"

static double clamp(double v, double lo, double hi)
{
    return v < lo ? lo : (v > hi ? hi : v);
}

/* sin and cos of 2 pi k s for k = 1..GS_WALK_HARMONICS, by angle addition from k = 1 (one sincos
 * per leg instead of one per term: the rhs runs tens of thousands of times per walk). */
static void harmonics(double s, double *sn, double *cs)
{
    const double w = 2.0 * M_PI * s, s1 = sin(w), c1 = cos(w);
    sn[0] = s1;
    cs[0] = c1;
    for (int k = 1; k < GS_WALK_HARMONICS; ++k) {
        sn[k] = sn[k - 1] * c1 + cs[k - 1] * s1;
        cs[k] = cs[k - 1] * c1 - sn[k - 1] * s1;
    }
}

/* theta(s) and d theta / ds of one Fourier series, from the harmonics of s. */
static void fourier(const double *c, const double *sn, const double *cs, double *theta, double *dtheta)
{
    double th = c[0], d = 0.0;
    for (int k = 1; k <= GS_WALK_HARMONICS; ++k) {
        const double a = c[2 * k - 1], b = c[2 * k];
        th += a * sn[k - 1] + b * cs[k - 1];
        d += 2.0 * M_PI * k * (a * cs[k - 1] - b * sn[k - 1]);
    }
    *theta = th;
    *dtheta = d;
}

/* c' of the ramp: towards its goal at 1 / T_ramp, easing in over the last 0.02 of the way so that
 * it settles at the goal instead of chattering about it. */
static double ramp_rate(const gs_walk *w, double c)
{
    const double gap = w->ramp_goal - c;
    return gap == 0.0 ? 0.0 : clamp(gap / 0.02, -1.0, 1.0) / w->ramp_s;
}

/* The set lean before its limits, at amplitude a (its base exactly p_set0 when walking): the
 * controller clamps it, the speed integral's anti-windup asks whether it is past a limit. */
static double set_lean(const gs_walk *w, double a, double v_est, double e_int)
{
    const double base = a < 1.0 ? w->pitch_stand + a * (w->pitch_set0 - w->pitch_stand) : w->pitch_set0;
    return base + w->speed_gain * (a * w->speed_target - v_est) + a * w->speed_igain * e_int;
}

/* The walking amplitude a of ramp c, and its rate a' = da/dc c'. */
static double amplitude(const gs_walk *w, double c, double *a_rate)
{
    if (c >= 1.0 - 1e-9) {  /* walking: exactly the walk without the ramp */
        *a_rate = 0.0;
        return 1.0;
    }
    const double cc = clamp(c, 0.0, 1.0);
    *a_rate = 6.0 * cc * (1.0 - cc) * ramp_rate(w, c);
    return cc * cc * (3.0 - 2.0 * cc);
}

void gs_walk_control(const gs_walk *w, const double *y, const double *inputs, double *tau, double *phase_rate,
                     double *pitch_set)
{
    const gs_system *sys = &w->system;
    const gs_model *m = sys->model;
    const int nq = m->nq, iz = m->nx + sys->nz;
    const double s = y[iz], v_est = y[iz + 1], e_int = y[iz + 2];
    double a_rate;
    const double a = amplitude(w, y[iz + 3], &a_rate);
    const double v_target = a * w->speed_target;
    const double p = -y[w->pitch_q], pdot = -y[nq + w->pitch_q];
    const double p_set = clamp(set_lean(w, a, v_est, e_int), w->pitch_set_min, w->pitch_set_max);
    const double r = clamp(1.0 + w->balance_gain * (p - p_set) + w->balance_rate_gain * pdot,
                           w->rate_min, w->rate_max);
    double load[2] = {0.0, 0.0}, share[2] = {0.0, 0.0};
    for (int c = 0; c < sys->ncontact; ++c)
        load[w->contact_side[c]] += inputs[sys->contact[c].input_fx + 1];
    if (load[0] + load[1] > 1.0) {
        share[0] = load[0] / (load[0] + load[1]);
        share[1] = load[1] / (load[0] + load[1]);
    }
    const double trunk = w->trunk_kp * (p - p_set) + w->trunk_kd * pdot;
    /* Phase resetting: a foot loaded before its heel strike is due (late swing) advances the phase
     * toward the strike, so the legs take up the stance instead of swinging on into the floor. */
    double sdot = r / w->period;
    if (w->strike_rate > 0.0 && a > 0.0)
        for (int side = 0; side < 2; ++side) {
            const double ss = s + 0.5 * side - floor(s + 0.5 * side);  /* this leg's phase in [0, 1) */
            if (ss > w->strike_window) {
                const double x = (ss - w->strike_window) / (1.0 - w->strike_window);
                sdot += w->strike_rate * share[side] * sin(M_PI * x);
            }
        }
    /* Standing still (the ramp at 0 and staying there) the phase waits; otherwise a floor of its rate
     * does not wait for the amplitude. */
    sdot *= (w->ramp_goal > 0.0 || y[iz + 3] > 0.0) ? w->ramp_rate_floor + (1.0 - w->ramp_rate_floor) * a : 0.0;
    double standing = 0.0;  /* the standing balance's ankle correction, weighted by 1 - a */
    if (a < 1.0 && w->com_point >= 0 && w->nfeet_points > 0) {
        double pts[2 * 64], feet = 0.0;
        m->points(y, sys->params, pts);
        for (int k = 0; k < w->nfeet_points; ++k)
            feet += pts[2 * w->feet_point[k]] / w->nfeet_points;
        standing = (1.0 - a) * (w->stand_com_gain * (pts[2 * w->com_point] - feet - w->stand_com_offset)
                                + w->stand_speed_gain * y[w->speed_u]);
    }
    double sn[2][GS_WALK_HARMONICS], cs[2][GS_WALK_HARMONICS];
    harmonics(s, sn[0], cs[0]);
    harmonics(s + 0.5, sn[1], cs[1]);
    for (int j = 0; j < 6; ++j) {
        const int kind = j % 3, side = j < 3 ? 0 : 1;
        double ref, dref;
        fourier(w->fourier[kind], sn[side], cs[side], &ref, &dref);
        dref *= sdot;
        double extra = 0.0;
        if (kind == 0) {
            const double free = w->swing_world * (1.0 - share[side]);
            ref += free * p;  /* Winter's hip angle is the thigh's, measured from an upright HAT */
            dref += free * pdot;
            /* Foot placement: too fast, the swing foot lands further ahead and brakes the body. */
            ref += (1.0 - share[side]) * w->placement_gain * (v_est - v_target);
            extra = -share[side] * trunk;
        }
        /* The gait grows out of (and shrinks back to) the standing posture with the amplitude. */
        if (a < 1.0) {
            dref = a * dref + a_rate * (ref - w->stand[kind]);
            ref = w->stand[kind] + a * (ref - w->stand[kind]);
            if (kind == 2 && w->ramp_goal >= 1.0) {  /* starting */
                const double cc = clamp(y[iz + 3], 0.0, 1.0);
                ref += w->start_lean * sin(M_PI * cc);
                dref += w->start_lean * M_PI * cos(M_PI * cc) * ramp_rate(w, y[iz + 3]);
            }
        }
        if (kind == 2)
            ref -= standing;
        const int q = w->joint_q[j];
        const double t = w->kp[kind] * (ref - y[q]) + w->kd[kind] * (dref - y[nq + q]) + extra;
        tau[j] = clamp(t, -w->tau_max[kind], w->tau_max[kind]);
    }
    *phase_rate = sdot;
    *pitch_set = p_set;
}

void gs_walk_control_at(const gs_walk *w, const double *y, double *tau, double *phase_rate, double *pitch_set)
{
    double inputs[GS_MAX_INPUTS], zdot[GS_MAX_CONTACTS];
    gs_system_inputs(&w->system, y, inputs, zdot);
    gs_walk_control(w, y, inputs, tau, phase_rate, pitch_set);
}

int gs_walk_rhs(const gs_walk *w, double t, const double *y, double *ydot)
{
    const gs_system *s = &w->system;
    const gs_model *m = s->model;
    const int iz = m->nx + s->nz;
    double inputs[GS_MAX_INPUTS], tau[6], sdot, p_set;
    gs_system_inputs(s, y, inputs, ydot + m->nx);
    gs_walk_control(w, y, inputs, tau, &sdot, &p_set);
    for (int j = 0; j < 6; ++j)
        inputs[w->joint_input[j]] += tau[j];
    if (w->push_input >= 0 && w->push_duration > 0.0 && t > w->push_t0 && t < w->push_t0 + w->push_duration) {
        const double shape = sin(M_PI * (t - w->push_t0) / w->push_duration);
        inputs[w->push_input] += w->push_fx * shape;
        inputs[w->push_input + 1] += w->push_fy * shape;
    }
    int rc = m->rhs(t, y, inputs, s->params, ydot);
    ydot[iz] = sdot;
    ydot[iz + 1] = (y[w->speed_u] - y[iz + 1]) / w->speed_tau;
    /* The integral of the speed error, held while the set lean is at a limit that the error pushes
     * it past (no wind-up: a walk that cannot reach its speed does not store a lean it cannot use). */
    double a_rate;
    const double a = amplitude(w, y[iz + 3], &a_rate);
    const double err = a * w->speed_target - y[iz + 1];
    const double lean = set_lean(w, a, y[iz + 1], y[iz + 2]);
    const int held = (lean >= w->pitch_set_max && err * w->speed_igain > 0.0)
                     || (lean <= w->pitch_set_min && err * w->speed_igain < 0.0);
    ydot[iz + 2] = held ? 0.0 : a * err;  /* standing, nothing to integrate */
    ydot[iz + 3] = ramp_rate(w, y[iz + 3]);
    return rc;
}

int gs_walk_nevents(const gs_walk *w)
{
    return w->system.ncontact + 3 + w->nwatch;
}

void gs_walk_events(const gs_walk *w, const double *y, double *g)
{
    const gs_model *m = w->system.model;
    const int nc = w->system.ncontact;
    gs_system_clearance(&w->system, y, g);
    g[nc] = y[w->hip_y_q] - w->hip_min;
    g[nc + 1] = w->pitch_limit - fabs(y[w->pitch_q]);
    if (w->nwatch > 0) {
        double pts[2 * 64];
        m->points(y, w->system.params, pts);
        for (int k = 0; k < w->nwatch; ++k)
            g[nc + 2 + k] = pts[2 * w->watch_point[k] + 1];
    }
    g[nc + 2 + w->nwatch] = w->phase_stop - y[m->nx + w->system.nz];
}
