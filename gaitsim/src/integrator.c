/* integrator.c: embedded Rosenbrock(-W) integration with dense output and events.
 *
 * Transformed form (Hairer & Wanner, Solving ODEs II, IV.7 (7.25)): with Gamma the lower-triangular
 * stage matrix (constant diagonal gamma) and alpha the propagation matrix,
 *   (I/(h gamma) - J) u_i = f(y + sum_j a_ij u_j) + sum_j (c_ij / h) u_j,   y1 = y + sum_i m_i u_i,
 *   a = alpha Gamma^-1,  c = diag(1/gamma) - Gamma^-1,  m = b Gamma^-1 (and m_hat for the estimate).
 * Stages sample f at their own times t + h sum_j alpha_ij, but the method has no df/dt term: it keeps
 * its order for autonomous systems only (the gait models are; time-dependent control enters
 * through states, such as a phase variable).
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "gaitsim_integrator.h"

#define MAX_STAGES 4

typedef struct tableau {
    const char *name;
    int stages, order;          /* order of the main method; the embedded one is order - 1 */
    int w_method;               /* keeps its order with an inexact Jacobian: J may be reused */
    double alpha[MAX_STAGES][MAX_STAGES], gamma[MAX_STAGES][MAX_STAGES], b[MAX_STAGES], b_hat[MAX_STAGES];
} tableau;

/* Coefficients as registered in PETSc's TSROSW (src/ts/impls/rosw/rosw.c). */
static const tableau TABLEAUS[] = {
    {"ROS34PW2 (Rang & Angermann 2005)", 4, 3, 1,
     {{0, 0, 0, 0},
      {8.7173304301691801e-01, 0, 0, 0},
      {8.4457060015369423e-01, -1.1299064236484185e-01, 0, 0},
      {0, 0, 1.0, 0}},
     {{4.3586652150845900e-01, 0, 0, 0},
      {-8.7173304301691801e-01, 4.3586652150845900e-01, 0, 0},
      {-9.0338057013044082e-01, 5.4180672388095326e-02, 4.3586652150845900e-01, 0},
      {2.4212380706095346e-01, -1.2232505839045147e+00, 5.4526025533510214e-01, 4.3586652150845900e-01}},
     {2.4212380706095346e-01, -1.2232505839045147e+00, 1.5452602553351020e+00, 4.3586652150845900e-01},
     {3.7810903145819369e-01, -9.6042292212423178e-02, 5.0000000000000000e-01, 2.1793326075422950e-01}},
    {"RODAS3 (Sandu et al. 1997)", 4, 3, 0,
     {{0, 0, 0, 0}, {0, 0, 0, 0}, {1.0, 0, 0, 0}, {0.75, -0.25, 0.5, 0}},
     {{0.5, 0, 0, 0}, {1.0, 0.5, 0, 0}, {-0.25, -0.25, 0.5, 0}, {1.0 / 12, 1.0 / 12, -2.0 / 3, 0.5}},
     {5.0 / 6, -1.0 / 6, -1.0 / 6, 0.5},
     {0.75, -0.25, 0.5, 0}},
};

typedef struct transformed {
    int s, order, w_method;
    double gamma;
    double a[MAX_STAGES][MAX_STAGES], c[MAX_STAGES][MAX_STAGES], m[MAX_STAGES], e[MAX_STAGES];  /* e = m - m_hat */
    double stage_time[MAX_STAGES];  /* sum_j alpha_ij: where stage i samples f, in steps */
} transformed;

static void transform(const tableau *tb, transformed *tr)
{
    int s = tb->stages;
    double inv[MAX_STAGES][MAX_STAGES] = {{0}};
    for (int i = 0; i < s; ++i) {  /* inverse of the lower-triangular Gamma, column by column */
        for (int j = 0; j <= i; ++j) {
            double v = (i == j) ? 1.0 : 0.0;
            for (int k = j; k < i; ++k)
                v -= tb->gamma[i][k] * inv[k][j];
            inv[i][j] = v / tb->gamma[i][i];
        }
    }
    memset(tr, 0, sizeof(*tr));
    tr->s = s;
    tr->order = tb->order;
    tr->w_method = tb->w_method;
    tr->gamma = tb->gamma[0][0];
    for (int i = 0; i < s; ++i) {
        for (int j = 0; j < s; ++j) {
            double acc = 0.0;
            for (int k = 0; k < s; ++k)
                acc += tb->alpha[i][k] * inv[k][j];
            tr->a[i][j] = acc;
            tr->c[i][j] = (i == j ? 1.0 / tb->gamma[i][i] : 0.0) - inv[i][j];
        }
        double m = 0.0, mh = 0.0;
        tr->stage_time[i] = 0.0;
        for (int k = 0; k < s; ++k)
            tr->stage_time[i] += tb->alpha[i][k];
        for (int k = 0; k < s; ++k) {
            m += tb->b[k] * inv[k][i];
            mh += tb->b_hat[k] * inv[k][i];
        }
        tr->m[i] = m;
        tr->e[i] = m - mh;
    }
}

/* In-place LU with partial pivoting of the n x n row-major A. Returns 0, or 1 if singular. */
static int lu_factor(int n, double *A, int *piv)
{
    for (int k = 0; k < n; ++k) {
        int p = k;
        double best = fabs(A[k * n + k]);
        for (int i = k + 1; i < n; ++i)
            if (fabs(A[i * n + k]) > best) {
                best = fabs(A[i * n + k]);
                p = i;
            }
        piv[k] = p;
        if (!(best > 0.0) || !isfinite(best))
            return 1;
        if (p != k)
            for (int j = 0; j < n; ++j) {
                double tmp = A[k * n + j];
                A[k * n + j] = A[p * n + j];
                A[p * n + j] = tmp;
            }
        double inv = 1.0 / A[k * n + k];
        for (int i = k + 1; i < n; ++i) {
            double l = A[i * n + k] *= inv;
            if (l != 0.0)
                for (int j = k + 1; j < n; ++j)
                    A[i * n + j] -= l * A[k * n + j];
        }
    }
    return 0;
}

static void lu_solve(int n, const double *LU, const int *piv, double *b)
{
    /* lu_factor swapped whole rows (the L part too), so all interchanges come first, as in LAPACK. */
    for (int k = 0; k < n; ++k)
        if (piv[k] != k) {
            double tmp = b[k];
            b[k] = b[piv[k]];
            b[piv[k]] = tmp;
        }
    for (int i = 1; i < n; ++i) {
        double v = b[i];
        for (int k = 0; k < i; ++k)
            v -= LU[i * n + k] * b[k];
        b[i] = v;
    }
    for (int i = n - 1; i >= 0; --i) {
        double v = b[i];
        for (int j = i + 1; j < n; ++j)
            v -= LU[i * n + j] * b[j];
        b[i] = v / LU[i * n + i];
    }
}

/* The Newton matrix c I - J of every stage (c = 1 / (h gamma)), factored and solved. With k
 * positions whose rates are the next k states (J's first k rows are [0 I 0]), the positions'
 * unknowns follow from their rates', x_q = (b_q + x_u) / c, which leaves a system in the other
 * m = n - k states:
 *   (c I - J_rr - J_rq / c on the rate columns) x_r = b_r + J_rq b_q / c,
 * with J_rq the position columns of rows k..n-1: for the 22-state walk, a 13 x 13 factorization in
 * place of 22 x 22 (a fifth of the work) and solves of about half the work. k = 0: the full matrix. */
typedef struct newton {
    int n, k;
    double c;
    double *LU, *work;  /* LU: m x m (or n x n); work: m */
    int *piv;
} newton;

static int newton_factor(newton *nw, const double *J, double c)
{
    const int n = nw->n, k = nw->k, m = n - k;
    nw->c = c;
    for (int i = 0; i < m; ++i) {
        const double *jrow = J + (size_t)(k + i) * n;
        double *row = nw->LU + (size_t)i * m;
        for (int j = 0; j < m; ++j)
            row[j] = -jrow[k + j];
        for (int j = 0; j < k; ++j)
            row[j] -= jrow[j] / c;
        row[i] += c;
    }
    return lu_factor(m, nw->LU, nw->piv);
}

static void newton_solve(const newton *nw, const double *J, double *b)
{
    const int n = nw->n, k = nw->k, m = n - k;
    if (k == 0) {
        lu_solve(n, nw->LU, nw->piv, b);
        return;
    }
    const double inv_c = 1.0 / nw->c;
    double *r = nw->work;
    for (int i = 0; i < m; ++i) {
        const double *jrow = J + (size_t)(k + i) * n;
        double v = 0.0;
        for (int j = 0; j < k; ++j)
            v += jrow[j] * b[j];
        r[i] = b[k + i] + inv_c * v;
    }
    lu_solve(m, nw->LU, nw->piv, r);
    for (int j = 0; j < k; ++j)
        b[j] = (b[j] + r[j]) * inv_c;
    memcpy(b + k, r, sizeof(double) * m);
}

/* The state at t0 + theta h, theta in [0, 1], between the accepted (y0, f0) and (y1, f1).
 * k = 0: cubic Hermite in every component. k > 0 (second-order structure: the first k are positions,
 * the next k their rates): cubic Hermite in the positions, whose derivatives are the rates, the
 * rates as that cubic's time derivative (a quadratic through u0 and u1 whose mean is the
 * positions' change), and the rest linear. A rate's own derivative is stiff where a foot sticks
 * (the friction law's steep slope at small slip): an L-stable step lands near the slow manifold,
 * but f there is a large multiple of the small distance from it, and a cubic through it swings far
 * off between the steps. The walk's horizontal ground reaction chattered at about 115 Hz between
 * -1.3 and +0.9 BW in the output that way, while the steps themselves were smooth. */
static void dense(int n, int k, double theta, double h, const double *y0, const double *f0, const double *y1,
                  const double *f1, double *out)
{
    const double t = theta, a = t * (t - 1.0), da = 2.0 * t - 1.0;
    const int cubic = k > 0 ? k : n;
    for (int i = 0; i < cubic; ++i) {
        const double dy = y1[i] - y0[i], shape = (1.0 - 2.0 * t) * dy + (t - 1.0) * h * f0[i] + t * h * f1[i];
        out[i] = (1.0 - t) * y0[i] + t * y1[i] + a * shape;
        if (k > 0)
            out[k + i] = (dy + da * shape + a * (h * (f0[i] + f1[i]) - 2.0 * dy)) / h;
    }
    for (int i = k > 0 ? 2 * k : n; i < n; ++i)
        out[i] = (1.0 - t) * y0[i] + t * y1[i];
}

static double wall_seconds(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

static int all_finite(int n, const double *v)
{
    for (int i = 0; i < n; ++i)
        if (!isfinite(v[i]))
            return 0;
    return 1;
}

/* The side of g: +1 or -1, with g = 0 counted as the side it was on. */
static int side_of(double g, int previous)
{
    return g > 0.0 ? 1 : (g < 0.0 ? -1 : previous);
}

/* Log the crossings (theta[k] <= 1) in time order and move their sides over. */
static void log_events(int nevents, double *theta, double t, double h, int *sign, gs_stats *st, int max_events,
                       double *event_t, int *event_index, int *event_dir)
{
    for (;;) {
        int k_min = -1;
        for (int k = 0; k < nevents; ++k)
            if (theta[k] <= 1.0 && (k_min < 0 || theta[k] < theta[k_min]))
                k_min = k;
        if (k_min < 0)
            return;
        if (st->events < max_events) {
            event_t[st->events] = t + theta[k_min] * h;
            event_index[st->events] = k_min;
            event_dir[st->events] = -sign[k_min];
        }
        st->events++;
        sign[k_min] = -sign[k_min];
        theta[k_min] = 2.0;
    }
}

typedef struct workspace {
    double *J, *LU, *u, *ynew, *fnew, *tmp, *err, *ytry, *fcur, *gprev, *gnew, *gtry, *theta, *ydense, *reduced;
    int *piv, *sign;
} workspace;

static int finish(gs_stats *st, int status, double t, const char *fmt, double value)
{
    st->status = status;
    st->t_reached = t;
    if (fmt)
        snprintf(st->message, sizeof st->message, fmt, value, t);
    else
        snprintf(st->message, sizeof st->message, "integrated to t = %.9g s", t);
    return status;
}

/* Refuse a request before anything is integrated; the message names the argument. */
static int refuse(gs_stats *st, double t0, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(st->message, sizeof st->message, fmt, ap);
    va_end(ap);
    st->status = GS_BAD_INPUT;
    st->t_reached = t0;
    return GS_BAD_INPUT;
}

static int finite_non_negative(double v)
{
    return isfinite(v) && v >= 0.0;
}

int gs_integrate(int n, gs_rhs_fn f, void *ctx, gs_event_fn events, int nevents, double t0, const double *y0,
                 int nout, const double *t_out, double *y_out, const gs_options *opt, gs_stats *st,
                 int max_events, double *event_t, int *event_index, int *event_dir)
{
    memset(st, 0, sizeof(*st));
    st->stop_event = -1;
    if (n <= 0 || nout <= 0 || !f || !y0 || !t_out || !y_out || !opt ||
        opt->method < 0 || opt->method >= (int)(sizeof TABLEAUS / sizeof TABLEAUS[0]) ||
        (nevents > 0 && !events) || nevents < 0 || max_events < 0 ||
        (max_events > 0 && !(event_t && event_index && event_dir)))
        return refuse(st, t0, "bad arguments: sizes (n = %d, nout = %d, nevents = %d, max_events = %d), "
                      "pointers or method", n, nout, nevents, max_events);
    for (size_t i = 0; i < (size_t)nout * (size_t)n; ++i)
        y_out[i] = NAN;
    /* Checked here as well as in the Python face, so that a C caller cannot start a run that
       returns NaN as a success (a non-finite start or end) or never ends (no cap). */
    if (!isfinite(t0))
        return refuse(st, t0, "t0 is %g: the start time must be finite", t0);
    for (int i = 0; i < n; ++i)
        if (!isfinite(y0[i]))
            return refuse(st, t0, "y0[%d] is %g: the state must be finite", i, y0[i]);
    for (int i = 0; i < nout; ++i) {
        if (!isfinite(t_out[i]))
            return refuse(st, t0, "t_out[%d] is %g: output times must be finite", i, t_out[i]);
        if (i > 0 && !(t_out[i] > t_out[i - 1]))
            return refuse(st, t0, "t_out[%d] = %.17g s does not follow t_out[%d] = %.17g s: output times must "
                          "be strictly increasing", i, t_out[i], i - 1, t_out[i - 1]);
    }
    if (!(t_out[0] >= t0))
        return refuse(st, t0, "t_out[0] = %.17g s is before t0 = %.17g s", t_out[0], t0);
    if (!(isfinite(opt->rtol) && opt->rtol > 0.0) || !(isfinite(opt->atol) && opt->atol > 0.0))
        return refuse(st, t0, "rtol = %g, atol = %g: tolerances must be positive and finite", opt->rtol, opt->atol);
    if (!finite_non_negative(opt->h_init) || !finite_non_negative(opt->h_max) || !finite_non_negative(opt->h_event))
        return refuse(st, t0, "h_init = %g, h_max = %g, h_event = %g s: step sizes must be finite and not negative "
                      "(0: the default)", opt->h_init, opt->h_max, opt->h_event);
    if (opt->second_order < 0 || 2 * opt->second_order > n)
        return refuse(st, t0, "second_order = %d with n = %d states: it counts positions whose rates follow them, "
                      "0 to n / 2", opt->second_order, n);
    if (opt->max_steps < 0 || !finite_non_negative(opt->max_wall_s) || opt->jacobian_max_age < 0)
        return refuse(st, t0, "max_steps = %ld, max_wall_s = %g s, jacobian_max_age = %d: caps must be finite and "
                      "not negative (0: the default)", opt->max_steps, opt->max_wall_s, opt->jacobian_max_age);
    const long max_steps = opt->max_steps > 0 ? opt->max_steps : GS_DEFAULT_MAX_STEPS;
    const double max_wall_s = opt->max_wall_s > 0.0 ? opt->max_wall_s : GS_DEFAULT_MAX_WALL_S;
    if (opt->h_max > 0.0 && (t_out[nout - 1] - t0) / opt->h_max > (double)max_steps)
        return refuse(st, t0, "h_max = %g s needs at least %.3g steps from t0 = %g s to t_out[-1] = %g s, more than "
                      "max_steps = %ld: raise h_max or max_steps", opt->h_max, (t_out[nout - 1] - t0) / opt->h_max,
                      t0, t_out[nout - 1], max_steps);

    transformed tr;
    transform(&TABLEAUS[opt->method], &tr);
    const int s = tr.s;
    workspace w;
    size_t nn = (size_t)n * n;
    double *block = calloc(2 * nn + (size_t)n * (MAX_STAGES + 9) + 4 * (size_t)(nevents + 1), sizeof(double));
    int *iblock = calloc((size_t)n + nevents + 1, sizeof(int));
    if (!block || !iblock) {
        free(block);
        free(iblock);
        return finish(st, GS_BAD_INPUT, t0, "out of memory (n = %g) at t = %g s", n);
    }
    w.J = block;
    w.LU = w.J + nn;
    w.u = w.LU + nn;
    w.ynew = w.u + (size_t)n * MAX_STAGES;
    w.fnew = w.ynew + n;
    w.tmp = w.fnew + n;
    w.err = w.tmp + n;
    w.ytry = w.err + n;
    w.fcur = w.ytry + n;
    w.ydense = w.fcur + n;
    double *y = w.ydense + n;
    w.gprev = y + n;
    w.gnew = w.gprev + nevents + 1;
    w.gtry = w.gnew + nevents + 1;
    w.theta = w.gtry + nevents + 1;
    w.reduced = w.theta + nevents + 1;
    w.piv = iblock;
    w.sign = iblock + n;
    newton nw = {n, opt->second_order, 0.0, w.LU, w.reduced, w.piv};

    const double rtol = opt->rtol, atol = opt->atol;
    const double t_end = t_out[nout - 1];
    const double h_max = opt->h_max > 0.0 ? opt->h_max : INFINITY;
    const double h_event = opt->h_event > 0.0 ? opt->h_event : 1e-5;
    const int max_age = tr.w_method ? (opt->jacobian_max_age > 0 ? opt->jacobian_max_age : 1) : 1;
    const double start_wall = wall_seconds();
    double t = t0, h, h_factored = 0.0;
    int status = GS_SUCCESS, out_i = 0, need_jac = 1, jac_age = 0, failures = 0, last_rejected = 0;
    unsigned long iterations = 0;  /* every pass of the loop, also those that count no step */

    memcpy(y, y0, sizeof(double) * n);
    st->rhs_evals++;
    int rc = f(ctx, t, y, w.fcur);
    if (rc != 0 || !all_finite(n, w.fcur)) {
        free(block);
        free(iblock);
        return finish(st, rc ? GS_RHS_FAILURE : GS_NONFINITE, t,
                      "right-hand side failed (code %g, or not finite) at the initial state, t = %g s", rc);
    }
    if (nevents > 0) {
        events(ctx, t, y, w.gprev);
        for (int k = 0; k < nevents; ++k)
            w.sign[k] = w.gprev[k] >= 0.0 ? 1 : -1;
        for (int k = 0; k < nevents && opt->terminal; ++k)
            if (opt->terminal[k] && !(w.gprev[k] > 0.0)) {  /* already past it: stop before starting */
                memcpy(y_out, y, sizeof(double) * n);
                st->nout_filled = t_out[0] <= t ? 1 : 0;
                st->stop_event = k;
                finish(st, GS_STOPPED, t, "terminal event %g is not positive at the start, t = %.9g s", k);
                free(block);
                free(iblock);
                return st->status;
            }
    }
    while (out_i < nout && t_out[out_i] <= t) {
        memcpy(y_out + (size_t)out_i * n, y, sizeof(double) * n);
        out_i++;
    }
    if (opt->h_init > 0.0) {
        h = opt->h_init;
    } else {  /* one explicit-Euler step should change y by about the tolerance */
        double sc = 0.0;
        for (int i = 0; i < n; ++i) {
            double r = w.fcur[i] / (atol + rtol * fabs(y[i]));
            sc += r * r;
        }
        sc = sqrt(sc / n);
        h = sc > 0.0 ? 0.01 * pow(1.0 / sc, 1.0) : 1e-3;
        if (h > 1e-2)
            h = 1e-2;
        if (h < 1e-8)
            h = 1e-8;
    }

    while (t < t_end && status == GS_SUCCESS) {
        if (st->steps + st->rejected >= max_steps) {
            status = finish(st, GS_MAX_STEPS, t, "step limit (%g) reached at t = %g s", (double)max_steps);
            break;
        }
        if ((iterations++ & 63) == 0 && wall_seconds() - start_wall > max_wall_s) {
            status = finish(st, GS_WALL_TIME, t, "wall-time limit (%g s) reached at t = %g s", max_wall_s);
            break;
        }
        double h_min = 16.0 * 2.220446049250313e-16 * fmax(fabs(t), 1.0);
        if (t_end - t <= h_min) {  /* round-off away from the end: that is the end */
            t = t_end;
            break;
        }
        if (h > h_max)
            h = h_max;
        if (t + h > t_end - h_min)  /* reach t_end exactly, never leave a sliver of a step */
            h = t_end - t;
        if (h < h_min) {
            status = finish(st, GS_STEP_UNDERFLOW, t, "step size %.3g s below the round-off limit at t = %.9g s", h);
            break;
        }

        if (need_jac && opt->jacobian) {
            if (opt->jacobian(ctx, t, y, w.fcur, w.J)) {
                status = finish(st, GS_RHS_FAILURE, t, "the Jacobian failed at t = %g s", t);
                break;
            }
            if (!all_finite(n * n, w.J)) {
                status = finish(st, GS_NONFINITE, t, "the Jacobian is not finite at t = %g s", t);
                break;
            }
        } else if (need_jac) {  /* forward differences around (t, y) */
            for (int j = 0; j < n; ++j) {
                double yj = y[j], d = 1.4901161193847656e-08 * fmax(fabs(yj), 1e-3);
                y[j] = yj + d;
                st->rhs_evals++;
                int bad = f(ctx, t, y, w.tmp);
                y[j] = yj;
                if (bad) {
                    status = finish(st, GS_RHS_FAILURE, t, "right-hand side failed in the Jacobian (column %g) at t = %g s", j);
                    break;
                }
                if (!all_finite(n, w.tmp)) {
                    status = finish(st, GS_NONFINITE, t, "right-hand side not finite in the Jacobian (column %g) at t = %g s", j);
                    break;
                }
                for (int i = 0; i < n; ++i)
                    w.J[(size_t)i * n + j] = (w.tmp[i] - w.fcur[i]) / d;
            }
            if (status)
                break;
        }
        if (need_jac) {
            st->jacobians++;
            need_jac = 0;
            jac_age = 0;
            h_factored = 0.0;
        }
        if (h != h_factored) {
            st->factorizations++;
            if (newton_factor(&nw, w.J, 1.0 / (h * tr.gamma))) {
                h_factored = 0.0;
                h *= 0.25;
                need_jac = 1;
                if (++failures > 20)
                    status = finish(st, GS_SINGULAR, t, "iteration matrix singular (h = %.3g s) at t = %.9g s", h);
                continue;
            }
            h_factored = h;
        }

        /* Stages. */
        int stage_failed = 0;
        for (int i = 0; i < s && !stage_failed; ++i) {
            double *ui = w.u + (size_t)i * n;
            if (i == 0) {
                memcpy(ui, w.fcur, sizeof(double) * n);
            } else {
                memcpy(w.ytry, y, sizeof(double) * n);
                for (int j = 0; j < i; ++j)
                    if (tr.a[i][j] != 0.0) {
                        const double *uj = w.u + (size_t)j * n;
                        for (int k = 0; k < n; ++k)
                            w.ytry[k] += tr.a[i][j] * uj[k];
                    }
                st->rhs_evals++;
                if (f(ctx, t + tr.stage_time[i] * h, w.ytry, ui) != 0 || !all_finite(n, ui)) {
                    stage_failed = 1;
                    break;
                }
            }
            for (int j = 0; j < i; ++j)
                if (tr.c[i][j] != 0.0) {
                    const double *uj = w.u + (size_t)j * n;
                    double cj = tr.c[i][j] / h;
                    for (int k = 0; k < n; ++k)
                        ui[k] += cj * uj[k];
                }
            newton_solve(&nw, w.J, ui);
        }
        double err = INFINITY;
        if (!stage_failed) {
            memcpy(w.ynew, y, sizeof(double) * n);
            memset(w.err, 0, sizeof(double) * n);
            for (int i = 0; i < s; ++i) {
                const double *ui = w.u + (size_t)i * n;
                for (int k = 0; k < n; ++k) {
                    w.ynew[k] += tr.m[i] * ui[k];
                    w.err[k] += tr.e[i] * ui[k];
                }
            }
            /* Filter the estimate through (I - h gamma J)^-1 (as Radau5's improved estimate does):
               it leaves non-stiff components as they are to O(h) and damps the stiff ones, whose
               raw estimate (the embedded method is not L-stable) would force h into the explicit
               stability region of the fastest mode, e.g. the near-rigid friction of a foot at rest.
               With filter_fresh_only, only through a Jacobian of this step's state: a reused one
               damps the modes that were stiff where it was taken (a contact since loaded, lifted
               or sliding) and hides the error of the rest. On the walk, a Jacobian kept 20 steps
               left the hip 2.6 mm off at rtol 5e-5 with every step's estimate met; with the raw
               estimate on reused Jacobians, 0.4 mm at about the same cost. */
            if (!opt->filter_fresh_only || jac_age == 0) {
                newton_solve(&nw, w.J, w.err);
                for (int k = 0; k < n; ++k)
                    w.err[k] /= h * tr.gamma;
            }
            double acc = 0.0;
            for (int k = 0; k < n; ++k) {
                double sc = atol + rtol * fmax(fabs(y[k]), fabs(w.ynew[k]));
                double r = w.err[k] / sc;
                acc += r * r;
            }
            err = sqrt(acc / n);
            if (err <= 1.0 && !all_finite(n, w.ynew))
                err = INFINITY;  /* an infinite component can pass the scaled error test (inf / inf) */
            if (err <= 1.0) {
                st->rhs_evals++;
                if (f(ctx, t + h, w.ynew, w.fnew) != 0 || !all_finite(n, w.fnew))
                    err = INFINITY;  /* cannot continue from there: treat as a rejected step */
            }
        }
        if (!(err <= 1.0)) {  /* rejected: NaN, failed stage or too large an error */
            st->rejected++;
            last_rejected = 1;
            if (!isfinite(err)) {
                h *= 0.25;
                if (++failures > 40) {
                    status = finish(st, stage_failed ? GS_RHS_FAILURE : GS_NONFINITE, t,
                                    "no finite step found (h = %.3g s) at t = %.9g s", h);
                }
            } else {
                h *= fmax(0.2, 0.9 * pow(err, -1.0 / tr.order));
            }
            if (tr.w_method && jac_age > 0)
                need_jac = 1;  /* a stale Jacobian may be why */
            continue;
        }

        /* Accepted. Events on the dense output: locate every sign change in the step. */
        double t_new = t + h, theta_first = 2.0;
        int ncross = 0;
        if (nevents > 0) {
            events(ctx, t_new, w.ynew, w.gnew);
            for (int k = 0; k < nevents; ++k) {
                w.theta[k] = 2.0;  /* no crossing */
                int new_sign = side_of(w.gnew[k], w.sign[k]);
                if (new_sign == w.sign[k])
                    continue;
                /* Illinois (modified regula falsi) on theta in [0, 1]; g = 0 counts as the old side. */
                double lo = 0.0, hi = 1.0, glo = w.gprev[k], ghi = w.gnew[k];
                int last = 0;
                for (int it = 0; it < 60 && (hi - lo) * h > 1e-13 * fmax(1.0, fabs(t)); ++it) {
                    double mid = (glo != ghi) ? (glo * hi - ghi * lo) / (glo - ghi) : 0.5 * (lo + hi);
                    if (!(mid > lo && mid < hi))
                        mid = 0.5 * (lo + hi);
                    dense(n, nw.k, mid, h, y, w.fcur, w.ynew, w.fnew, w.ydense);
                    events(ctx, t + mid * h, w.ydense, w.gtry);
                    double gm = w.gtry[k];
                    if (side_of(gm, w.sign[k]) == w.sign[k]) {
                        lo = mid;
                        glo = gm;
                        if (last == -1)
                            ghi *= 0.5;
                        last = -1;
                    } else {
                        hi = mid;
                        ghi = gm;
                        if (last == 1)
                            glo *= 0.5;
                        last = 1;
                    }
                }
                w.theta[k] = hi;  /* the side past the crossing */
                ncross++;
                if (hi < theta_first)
                    theta_first = hi;
            }
        }
        int restart = ncross > 0 && opt->restart_on_events && theta_first < 1.0;
        double t_stop = restart ? t + theta_first * h : t_new;
        while (out_i < nout && t_out[out_i] <= t_stop) {
            double theta = (t_out[out_i] - t) / h;
            dense(n, nw.k, theta, h, y, w.fcur, w.ynew, w.fnew, y_out + (size_t)out_i * n);
            out_i++;
        }
        if (restart) {
            /* Every crossing up to the restart time is an event now (several spheres may touch
               at once); a later crossing is found again from the restart. */
            dense(n, nw.k, theta_first, h, y, w.fcur, w.ynew, w.fnew, w.ytry);
            events(ctx, t_stop, w.ytry, w.gtry);
            for (int k = 0; k < nevents; ++k)
                if (w.theta[k] <= theta_first || side_of(w.gtry[k], w.sign[k]) != w.sign[k])
                    w.theta[k] = theta_first;
                else
                    w.theta[k] = 2.0;
        }
        int stop = -1;  /* a terminal event falling through zero at the first crossing */
        if (ncross > 0 && opt->terminal)
            for (int k = 0; k < nevents && stop < 0; ++k)
                if (opt->terminal[k] && w.theta[k] <= theta_first && w.sign[k] > 0)
                    stop = k;
        if (ncross > 0)
            log_events(nevents, w.theta, t, h, w.sign, st, max_events, event_t, event_index, event_dir);
        st->steps++;
        failures = 0;
        if (stop >= 0) {
            memcpy(y, restart ? w.ytry : w.ynew, sizeof(double) * n);
            st->stop_event = stop;
            status = finish(st, GS_STOPPED, t_stop, "stopped at terminal event %g at t = %.9g s", stop);
            break;
        }
        if (restart) {  /* restart at the event with a small step and a fresh Jacobian */
            t = t_stop;
            memcpy(y, w.ytry, sizeof(double) * n);
            st->rhs_evals++;
            rc = f(ctx, t, y, w.fcur);
            if (rc != 0 || !all_finite(n, w.fcur)) {
                status = finish(st, rc ? GS_RHS_FAILURE : GS_NONFINITE, t,
                                "right-hand side failed (code %g, or not finite) after an event at t = %.9g s", rc);
                break;
            }
            memcpy(w.gprev, w.gtry, sizeof(double) * nevents);
            h = fmin(h, h_event);
            need_jac = 1;
            last_rejected = 0;
            continue;
        }
        memcpy(w.gprev, w.gnew, sizeof(double) * nevents);
        t = t_new;
        memcpy(y, w.ynew, sizeof(double) * n);
        memcpy(w.fcur, w.fnew, sizeof(double) * n);
        if (++jac_age >= max_age)
            need_jac = 1;
        double grow = err > 0.0 ? 0.9 * pow(err, -1.0 / tr.order) : 4.0;
        grow = fmin(4.0, fmax(0.2, grow));
        if (last_rejected && grow > 1.0)
            grow = 1.0;
        if (grow >= 1.0 && grow < 1.2)
            grow = 1.0;  /* keep h, and with it the factorization, for a small gain (as Radau5 does) */
        last_rejected = 0;
        h *= grow;
    }
    while (status == GS_SUCCESS && out_i < nout) {  /* t_out == t_end exactly, or round-off */
        memcpy(y_out + (size_t)out_i * n, y, sizeof(double) * n);
        out_i++;
    }
    st->nout_filled = out_i;
    if (status == GS_SUCCESS)
        finish(st, GS_SUCCESS, t, NULL, 0);
    if (st->events > max_events) {
        size_t used = strlen(st->message);
        snprintf(st->message + used, sizeof st->message - used, "; %ld events, only the first %d logged",
                 st->events, max_events);
    }
    free(block);
    free(iblock);
    return st->status;
}
