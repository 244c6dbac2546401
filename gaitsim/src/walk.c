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

/* theta(s), d theta / ds and d2 theta / ds2 of one Fourier series, from the harmonics of s. */
static void fourier(const double *c, const double *sn, const double *cs, double *theta, double *dtheta,
                    double *ddtheta)
{
    double th = c[0], d = 0.0, dd = 0.0;
    for (int k = 1; k <= GS_WALK_HARMONICS; ++k) {
        const double a = c[2 * k - 1], b = c[2 * k], wk = 2.0 * M_PI * k;
        th += a * sn[k - 1] + b * cs[k - 1];
        d += wk * (a * cs[k - 1] - b * sn[k - 1]);
        dd -= wk * wk * (a * sn[k - 1] + b * cs[k - 1]);
    }
    *theta = th;
    *dtheta = d;
    *ddtheta = dd;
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

/* The start gait's weight at the phase s (1 up to s_hold, 6 x^5 - 15 x^4 + 10 x^3 down to 0 by
 * s_fade), with its first and second derivatives by s; 0 without a start gait. */
static double start_weight(const gs_walk *w, double s, double *dw, double *ddw)
{
    *dw = *ddw = 0.0;
    if (!(w->start_fade > w->start_hold && s < w->start_fade))
        return 0.0;
    if (s <= w->start_hold)
        return 1.0;
    const double span = w->start_fade - w->start_hold, x = (w->start_fade - s) / span;
    *dw = -30.0 * x * x * (1.0 - x) * (1.0 - x) / span;
    *ddw = 60.0 * x * (1.0 - x) * (1.0 - 2.0 * x) / (span * span);
    return x * x * x * (10.0 + x * (-15.0 + 6.0 * x));
}

/* Each joint's Fourier target theta, d theta / ds and d2 theta / ds2 at its leg's phase (the right
 * leg at s, the left half a cycle on): all that the controller and its slopes need of the phase. */
static void trajectories(const gs_walk *w, double s, double *theta, double *dtheta, double *ddtheta)
{
    double sn[2][GS_WALK_HARMONICS], cs[2][GS_WALK_HARMONICS];
    harmonics(s, sn[0], cs[0]);
    harmonics(s + 0.5, sn[1], cs[1]);
    for (int j = 0; j < 6; ++j) {
        const int side = j < 3 ? 0 : 1;
        fourier(w->fourier[j % 3], sn[side], cs[side], &theta[j], &dtheta[j], &ddtheta[j]);
    }
    double dw, ddw;
    const double wt = start_weight(w, s, &dw, &ddw);
    if (wt > 0.0) {  /* the start gait's change, fading out */
        for (int j = 0; j < 6; ++j) {
            const int side = j < 3 ? 0 : 1;
            double d0, d1, d2;
            fourier(w->start_delta[j % 3], sn[side], cs[side], &d0, &d1, &d2);
            theta[j] += wt * d0;
            dtheta[j] += wt * d1 + dw * d0;
            ddtheta[j] += wt * d2 + 2.0 * dw * d1 + ddw * d0;
        }
    }
}

/* gs_walk_control with the trajectories at y's phase given (trajectories()). */
static void control_along(const gs_walk *w, const double *y, const double *inputs, const double *theta,
                          const double *dtheta, double *tau, double *phase_rate, double *pitch_set)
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
    for (int j = 0; j < 6; ++j) {
        const int kind = j % 3, side = j < 3 ? 0 : 1;
        double ref = theta[j], dref = dtheta[j] * sdot;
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

void gs_walk_control(const gs_walk *w, const double *y, const double *inputs, double *tau, double *phase_rate,
                     double *pitch_set)
{
    double theta[6], dtheta[6], ddtheta[6];
    trajectories(w, y[w->system.model->nx + w->system.nz], theta, dtheta, ddtheta);
    control_along(w, y, inputs, theta, dtheta, tau, phase_rate, pitch_set);
}

void gs_walk_control_at(const gs_walk *w, const double *y, double *tau, double *phase_rate, double *pitch_set)
{
    double inputs[GS_MAX_INPUTS], zdot[GS_MAX_CONTACTS];
    gs_system_inputs(&w->system, y, inputs, zdot);
    gs_walk_control(w, y, inputs, tau, phase_rate, pitch_set);
}

/* The push at the trunk at time t, added to the inputs. */
static void add_push(const gs_walk *w, double t, double *inputs)
{
    if (w->push_input >= 0 && w->push_duration > 0.0 && t > w->push_t0 && t < w->push_t0 + w->push_duration) {
        const double shape = sin(M_PI * (t - w->push_t0) / w->push_duration);
        inputs[w->push_input] += w->push_fx * shape;
        inputs[w->push_input + 1] += w->push_fy * shape;
    }
}

/* What the controller puts into the right-hand side at y, with the contact inputs: the joint
 * torques tau and the rates of its four states (phase, speed estimate, speed integral, ramp). */
static void controller(const gs_walk *w, const double *y, const double *inputs, const double *theta,
                       const double *dtheta, double *tau, double *rates)
{
    const int iz = w->system.model->nx + w->system.nz;
    double p_set;
    control_along(w, y, inputs, theta, dtheta, tau, &rates[0], &p_set);
    rates[1] = (y[w->speed_u] - y[iz + 1]) / w->speed_tau;
    /* The integral of the speed error, held while the set lean is at a limit that the error pushes
     * it past (no wind-up: a walk that cannot reach its speed does not store a lean it cannot use). */
    double a_rate;
    const double a = amplitude(w, y[iz + 3], &a_rate);
    const double err = a * w->speed_target - y[iz + 1];
    const double lean = set_lean(w, a, y[iz + 1], y[iz + 2]);
    const int held = (lean >= w->pitch_set_max && err * w->speed_igain > 0.0)
                     || (lean <= w->pitch_set_min && err * w->speed_igain < 0.0);
    /* Standing, nothing to integrate; and the integral waits for a start gait to fade: it removes a
     * lasting speed error, and the start's own rise to speed is none (integrated, its 1 m of error
     * left the human-like gait's walks from standing 0.06 m/s slow of their target, and falling). */
    double dw, ddw;
    rates[2] = held ? 0.0 : a * (1.0 - start_weight(w, y[iz], &dw, &ddw)) * err;
    rates[3] = ramp_rate(w, y[iz + 3]);
}

static int inside(double v, double lo, double hi)  /* a clamp passes slopes only strictly inside */
{
    return v > lo && v < hi;
}

static double ramp_slope(const gs_walk *w, double c)  /* d ramp_rate / dc */
{
    const double gap = w->ramp_goal - c;
    return (gap != 0.0 && fabs(gap / 0.02) < 1.0) ? -1.0 / (0.02 * w->ramp_s) : 0.0;
}

/* The controller's slopes, analytic: controller()'s torques and state rates differentiated by y
 * (ld entries), the loads through dinputs (d inputs/dy, ninput rows of ld). Each line follows a
 * line of control_along() and controller() (the walk Jacobian's test holds them to central
 * differences of the right-hand side); a clamp at its limit has slope 0. */
static void controller_slopes(const gs_walk *w, const double *y, const double *inputs, const double *dinputs,
                              int ld, const double *theta, const double *dtheta, const double *ddtheta,
                              double out[6 + GS_WALK_NSTATE][GS_WALK_MAX_Y])
{
    const gs_system *sys = &w->system;
    const gs_model *m = sys->model;
    const int nq = m->nq, iz = m->nx + sys->nz, is = iz, iv = iz + 1, ie = iz + 2, ic = iz + 3;
    const double s = y[is], v_est = y[iv], e_int = y[ie], c = y[ic];
    double a_rate;
    const double a = amplitude(w, c, &a_rate);
    /* Scalars' slopes along the ramp c (the only state the amplitude reads). */
    double da = 0.0, da_rate = 0.0;
    if (c < 1.0 - 1e-9 && c > 0.0 && c < 1.0) {
        da = 6.0 * c * (1.0 - c);
        da_rate = 6.0 * (1.0 - 2.0 * c) * ramp_rate(w, c) + 6.0 * c * (1.0 - c) * ramp_slope(w, c);
    }
    const double v_target = a * w->speed_target, dv_target = w->speed_target * da;  /* by c */
    const double p = -y[w->pitch_q], pdot = -y[nq + w->pitch_q];
    /* The lean's slopes: by v_est, e_int and c. */
    const double lean = set_lean(w, a, v_est, e_int);
    const double dlean_c = (a < 1.0 ? (w->pitch_set0 - w->pitch_stand) * da : 0.0) + w->speed_gain * dv_target
                           + w->speed_igain * e_int * da;
    const double dlean_v = -w->speed_gain, dlean_e = a * w->speed_igain;
    const int set_free = inside(lean, w->pitch_set_min, w->pitch_set_max);
    const double p_set = clamp(lean, w->pitch_set_min, w->pitch_set_max);
    const double rate_arg = 1.0 + w->balance_gain * (p - p_set) + w->balance_rate_gain * pdot;
    const int rate_free = inside(rate_arg, w->rate_min, w->rate_max);
    const double r = clamp(rate_arg, w->rate_min, w->rate_max);
    double g_pset[GS_WALK_MAX_Y], g_r[GS_WALK_MAX_Y], g_share0[GS_WALK_MAX_Y], g_trunk[GS_WALK_MAX_Y];
    double g_sdot[GS_WALK_MAX_Y], g_stand[GS_WALK_MAX_Y];
    for (int j = 0; j < ld; ++j)
        g_pset[j] = g_share0[j] = g_stand[j] = 0.0;
    if (set_free) {
        g_pset[iv] = dlean_v;
        g_pset[ie] = dlean_e;
        g_pset[ic] = dlean_c;
    }
    double load[2] = {0.0, 0.0}, share[2] = {0.0, 0.0};
    for (int k = 0; k < sys->ncontact; ++k)
        load[w->contact_side[k]] += inputs[sys->contact[k].input_fx + 1];
    if (load[0] + load[1] > 1.0) {
        const double sum = load[0] + load[1];
        share[0] = load[0] / sum;
        share[1] = load[1] / sum;
        for (int k = 0; k < sys->ncontact; ++k) {  /* d share0 = (load1 d load0 - load0 d load1) / sum^2 */
            const double wgt = (w->contact_side[k] == 0 ? load[1] : -load[0]) / (sum * sum);
            const double *dl = dinputs + (size_t)(sys->contact[k].input_fx + 1) * ld;
            for (int j = 0; j < ld; ++j)
                g_share0[j] += wgt * dl[j];
        }
    }
    for (int j = 0; j < ld; ++j) {
        const double dp = j == w->pitch_q ? -1.0 : 0.0, dpdot = j == nq + w->pitch_q ? -1.0 : 0.0;
        g_r[j] = rate_free ? w->balance_gain * (dp - g_pset[j]) + w->balance_rate_gain * dpdot : 0.0;
        g_trunk[j] = w->trunk_kp * (dp - g_pset[j]) + w->trunk_kd * dpdot;
        g_sdot[j] = g_r[j] / w->period;
    }
    double sdot = r / w->period;
    if (w->strike_rate > 0.0 && a > 0.0)
        for (int side = 0; side < 2; ++side) {
            const double ss = s + 0.5 * side - floor(s + 0.5 * side);
            if (ss > w->strike_window) {
                const double x = (ss - w->strike_window) / (1.0 - w->strike_window), sx = sin(M_PI * x);
                const double sg = side == 0 ? 1.0 : -1.0;  /* share1 = 1 - share0 */
                sdot += w->strike_rate * share[side] * sx;
                for (int j = 0; j < ld; ++j)
                    g_sdot[j] += w->strike_rate * sg * g_share0[j] * sx;
                g_sdot[is] += w->strike_rate * share[side] * cos(M_PI * x) * M_PI / (1.0 - w->strike_window);
            }
        }
    const int going = w->ramp_goal > 0.0 || c > 0.0;
    const double floor_share = going ? w->ramp_rate_floor + (1.0 - w->ramp_rate_floor) * a : 0.0;
    for (int j = 0; j < ld; ++j)
        g_sdot[j] *= floor_share;
    if (going)
        g_sdot[ic] += sdot * (1.0 - w->ramp_rate_floor) * da;
    sdot *= floor_share;
    double standing = 0.0;
    if (a < 1.0 && w->com_point >= 0 && w->nfeet_points > 0) {
        double pts[2 * 64], jac[2 * m->npoint * nq], feet = 0.0;
        m->points(y, sys->params, pts);
        m->points_jacobian(y, sys->params, jac);
        for (int k = 0; k < w->nfeet_points; ++k)
            feet += pts[2 * w->feet_point[k]] / w->nfeet_points;
        const double inner = w->stand_com_gain * (pts[2 * w->com_point] - feet - w->stand_com_offset)
                             + w->stand_speed_gain * y[w->speed_u];
        standing = (1.0 - a) * inner;
        for (int j = 0; j < nq; ++j) {
            double dfeet = 0.0;
            for (int k = 0; k < w->nfeet_points; ++k)
                dfeet += jac[(2 * w->feet_point[k]) * nq + j] / w->nfeet_points;
            g_stand[j] = (1.0 - a) * w->stand_com_gain * (jac[(2 * w->com_point) * nq + j] - dfeet);
        }
        g_stand[w->speed_u] += (1.0 - a) * w->stand_speed_gain;
        g_stand[ic] -= da * inner;
    }
    const double trunk = w->trunk_kp * (p - p_set) + w->trunk_kd * pdot;
    for (int jt = 0; jt < 6; ++jt) {
        const int kind = jt % 3, side = jt < 3 ? 0 : 1, q = w->joint_q[jt];
        const double sg = side == 0 ? 1.0 : -1.0;
        double g_ref[GS_WALK_MAX_Y], g_dref[GS_WALK_MAX_Y], g_extra[GS_WALK_MAX_Y];
        double ref = theta[jt], dref = dtheta[jt] * sdot, extra = 0.0;
        for (int j = 0; j < ld; ++j) {
            g_ref[j] = 0.0;
            g_dref[j] = dtheta[jt] * g_sdot[j];
            g_extra[j] = 0.0;
        }
        g_ref[is] += dtheta[jt];
        g_dref[is] += ddtheta[jt] * sdot;
        if (kind == 0) {
            const double free = w->swing_world * (1.0 - share[side]);
            const double place = w->placement_gain * (v_est - v_target);
            for (int j = 0; j < ld; ++j) {
                const double dshare = sg * g_share0[j], dfree = -w->swing_world * dshare;
                g_ref[j] += dfree * p - dshare * place;
                g_dref[j] += dfree * pdot;
                g_extra[j] = -(dshare * trunk + share[side] * g_trunk[j]);
            }
            g_ref[w->pitch_q] -= free;
            g_dref[nq + w->pitch_q] -= free;
            g_ref[iv] += (1.0 - share[side]) * w->placement_gain;
            g_ref[ic] -= (1.0 - share[side]) * w->placement_gain * dv_target;
            ref += free * p + (1.0 - share[side]) * place;
            dref += free * pdot;
            extra = -share[side] * trunk;
        }
        if (a < 1.0) {
            const double off = ref - w->stand[kind];
            for (int j = 0; j < ld; ++j) {
                g_dref[j] = a * g_dref[j] + a_rate * g_ref[j];
                g_ref[j] = a * g_ref[j];
            }
            g_dref[ic] += da * dref + da_rate * off;
            g_ref[ic] += da * off;
            dref = a * dref + a_rate * off;
            ref = w->stand[kind] + a * off;
            if (kind == 2 && w->ramp_goal >= 1.0) {
                const double cc = clamp(c, 0.0, 1.0), dcc = inside(c, 0.0, 1.0) ? 1.0 : 0.0;
                g_ref[ic] += w->start_lean * M_PI * cos(M_PI * cc) * dcc;
                g_dref[ic] += w->start_lean * M_PI * (-M_PI * sin(M_PI * cc) * dcc * ramp_rate(w, c)
                                                      + cos(M_PI * cc) * ramp_slope(w, c));
                ref += w->start_lean * sin(M_PI * cc);
                dref += w->start_lean * M_PI * cos(M_PI * cc) * ramp_rate(w, c);
            }
        }
        if (kind == 2) {
            ref -= standing;
            for (int j = 0; j < ld; ++j)
                g_ref[j] -= g_stand[j];
        }
        const double t = w->kp[kind] * (ref - y[q]) + w->kd[kind] * (dref - y[nq + q]) + extra;
        const int free_torque = inside(t, -w->tau_max[kind], w->tau_max[kind]);
        for (int j = 0; j < ld; ++j)
            out[jt][j] = free_torque ? w->kp[kind] * g_ref[j] + w->kd[kind] * g_dref[j] + g_extra[j] : 0.0;
        if (free_torque) {
            out[jt][q] -= w->kp[kind];
            out[jt][nq + q] -= w->kd[kind];
        }
    }
    /* The four state rates (controller()). */
    const double err = a * w->speed_target - v_est;
    const int held = (lean >= w->pitch_set_max && err * w->speed_igain > 0.0)
                     || (lean <= w->pitch_set_min && err * w->speed_igain < 0.0);
    for (int j = 0; j < ld; ++j) {
        out[6][j] = g_sdot[j];
        out[7][j] = out[8][j] = out[9][j] = 0.0;
    }
    out[7][w->speed_u] += 1.0 / w->speed_tau;
    out[7][iv] -= 1.0 / w->speed_tau;
    if (!held) {
        double dw, ddw;
        const double open = 1.0 - start_weight(w, s, &dw, &ddw);  /* the integral's share after the start gait */
        out[8][iv] = -a * open;
        out[8][ic] = open * (da * err + a * w->speed_target * da);
        out[8][is] = -dw * a * err;
    }
    out[9][ic] = ramp_slope(w, c);
}

int gs_walk_rhs(const gs_walk *w, double t, const double *y, double *ydot)
{
    const gs_system *s = &w->system;
    const gs_model *m = s->model;
    const int iz = m->nx + s->nz;
    double inputs[GS_MAX_INPUTS], tau[6], theta[6], dtheta[6], ddtheta[6];
    gs_system_inputs(s, y, inputs, ydot + m->nx);
    trajectories(w, y[iz], theta, dtheta, ddtheta);
    controller(w, y, inputs, theta, dtheta, tau, ydot + iz);
    for (int j = 0; j < 6; ++j)
        inputs[w->joint_input[j]] += tau[j];
    add_push(w, t, inputs);
    return m->rhs(t, y, inputs, s->params, ydot);
}

int gs_walk_jacobian(const gs_walk *w, double t, const double *y, const double *ydot, double *J)
{
    const gs_system *s = &w->system;
    const gs_model *m = s->model;
    const int nq = m->nq, nx = m->nx, iz = nx + s->nz, ny = iz + GS_WALK_NSTATE;
    double inputs[GS_MAX_INPUTS], zdot[GS_MAX_CONTACTS], dinputs[m->ninput * ny];  /* sized to the model */
    gs_system_inputs(s, y, inputs, zdot);
    gs_system_inputs_jacobian(s, y, ny, dinputs, J + (size_t)nx * ny);  /* and the bristle rows */
    double tau0[6], rate0[GS_WALK_NSTATE], theta[6], dtheta[6], ddtheta[6];
    double dctl[6 + GS_WALK_NSTATE][GS_WALK_MAX_Y];
    trajectories(w, y[iz], theta, dtheta, ddtheta);
    controller(w, y, inputs, theta, dtheta, tau0, rate0);
    controller_slopes(w, y, inputs, dinputs, ny, theta, dtheta, ddtheta, dctl);
    for (int j = 0; j < 6; ++j) {
        inputs[w->joint_input[j]] += tau0[j];
        double *row = dinputs + (size_t)w->joint_input[j] * ny;
        for (int i = 0; i < ny; ++i)
            row[i] += dctl[j][i];
    }
    add_push(w, t, inputs);
    memset(J, 0, sizeof(double) * (size_t)nq * ny);
    for (int i = 0; i < nq; ++i)
        J[(size_t)i * ny + nq + i] = 1.0;  /* q' = u */
    for (int k = 0; k < GS_WALK_NSTATE; ++k)
        memcpy(J + (size_t)(iz + k) * ny, dctl[6 + k], sizeof(double) * ny);
    return gs_accel_jacobian(m, s->params, y, inputs, ydot + nq, dinputs, ny, J + (size_t)nq * ny);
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
