/* gaitsim_integrator.h: a stiff, error-controlled Rosenbrock integrator in C (hand-written).
 *
 * It knows nothing of biomechanics (the SUNDIALS way): a right-hand side, optional event
 * functions, output times. Linearly implicit Rosenbrock-W methods need no Newton iteration: each
 * stage is one solve with (I/(h gamma) - J), LU-factored densely; J is the system's own (analytic:
 * gs_options.jacobian) or taken by forward differences.
 * The W-method (Rang & Angermann 2005, ROS34PW2) keeps its order with an approximate Jacobian, so
 * J is reused across steps and only refactored when h changes. Dense output is cubic Hermite (in
 * the positions, with second_order; see gs_options);
 * memory grows with the number of output times, never with the number of steps.
 */
#ifndef GAITSIM_INTEGRATOR_H
#define GAITSIM_INTEGRATOR_H

typedef int (*gs_rhs_fn)(void *ctx, double t, const double *y, double *ydot);  /* nonzero: failure */
typedef void (*gs_event_fn)(void *ctx, double t, const double *y, double *g);
/* dy'/dy at (t, y), whose y' is f (n x n, row-major into J); nonzero: failure. */
typedef int (*gs_jac_fn)(void *ctx, double t, const double *y, const double *f, double *J);

enum gs_method { GS_ROS34PW2 = 0, GS_RODAS3 = 1 };

enum gs_status {
    GS_SUCCESS = 0,
    GS_STEP_UNDERFLOW = 1,   /* step size fell below the round-off limit */
    GS_RHS_FAILURE = 2,      /* the right-hand side reported failure at every retry */
    GS_NONFINITE = 3,        /* NaN or Inf that step-size reduction could not cure */
    GS_MAX_STEPS = 4,
    GS_WALL_TIME = 5,
    GS_SINGULAR = 6,         /* iteration matrix singular at every retry */
    GS_BAD_INPUT = 7,
    GS_STOPPED = 8,          /* a terminal event was reached (t_reached is its time) */
};

/* The caps that apply when a run asks for none (0): a run always ends. 1e7 steps of the 18-state gait
 * model take minutes; every study here needs under 1e5. */
#define GS_DEFAULT_MAX_STEPS 10000000L
#define GS_DEFAULT_MAX_WALL_S 600.0

typedef struct gs_options {
    int method;             /* enum gs_method */
    double rtol, atol;      /* both finite and > 0 */
    double h_init;          /* first step, s (0: estimated) */
    double h_max;           /* largest step, s (0: unlimited); refused if the span needs more than max_steps */
    double h_event;         /* first step after an event restart, s (0: 1e-5) */
    long max_steps;         /* accepted + rejected steps; 0: GS_DEFAULT_MAX_STEPS, never unlimited */
    double max_wall_s;      /* 0: GS_DEFAULT_MAX_WALL_S, never unlimited */
    int jacobian_max_age;   /* W-method: accepted steps a Jacobian is reused (1: every step) */
    int restart_on_events;  /* locate each event and restart the step there (1) or only record (0) */
    const int *terminal;    /* per event: stop where it falls through zero (nonzero); NULL: none stops */
    int second_order;       /* k > 0: y[i]' = y[k + i] exactly for i < k (positions, then their rates), so
                               the Newton matrix is solved as a system in the other n - k states
                               (Hairer & Wanner II, IV.8 "second order problems"), and the dense
                               output's rates are its positions' cubic differentiated; 0: the
                               full matrix and cubic Hermite output everywhere */
    gs_jac_fn jacobian;     /* the system's own Jacobian (same ctx as f); NULL: forward differences */
    int filter_fresh_only;  /* filter the error estimate through the Newton matrix only with a
                               Jacobian taken at this step's start (integrator.c says why); 0: always */
} gs_options;

typedef struct gs_stats {
    long steps, rejected, rhs_evals, jacobians, factorizations, events;
    int status;             /* enum gs_status */
    double t_reached;
    int nout_filled;        /* output rows written (the rest are NaN on failure) */
    int stop_event;         /* the terminal event that stopped it (GS_STOPPED), else -1 */
    char message[256];
} gs_stats;

/* Integrate y' = f(y) (autonomous: t is passed to f, but no df/dt term is formed, so a system that
 * depends on t explicitly loses order) from t0 over the strictly increasing output times t_out (nout), writing
 * y at each into y_out (nout x n, row-major). Events: where a component of g changes sign, its time
 * is located on the dense output and logged (at most max_events: time, index, direction +1 rising,
 * -1 falling) and, with restart_on_events, the integration restarts there. Returns stats->status.
 * GS_BAD_INPUT (nothing integrated, the message names the argument) for: non-finite t0, y0 or
 * t_out, output times not strictly increasing or before t0, non-finite or non-positive
 * tolerances, negative or non-finite h_init, h_max, h_event, max_steps, max_wall_s. A success
 * has finite output rows only: a step to a non-finite state is rejected like a failed one. */
int gs_integrate(int n, gs_rhs_fn f, void *ctx, gs_event_fn events, int nevents, double t0, const double *y0,
                 int nout, const double *t_out, double *y_out, const gs_options *opt, gs_stats *stats,
                 int max_events, double *event_t, int *event_index, int *event_dir);

#endif
