/* gaitsim_walk.h: the walking controller, evaluated inside the C right-hand side (hand-written).
 *
 * The idea is Peasgood, Kubica & McPhee (2007, J. Comput. Nonlinear Dyn. 2:65-72): joint torques
 * track Fourier trajectories evaluated at a phase variable, not at clock time, and balance acts on
 * the phase rate. The laws and gains below are ours (the published gains are not available):
 *
 *   phase s (cycles), s' = r / T with the relative rate
 *     r = clamp(1 + k_b (p - p_set) + k_bd p', r_min, r_max),
 *   p = forward pitch of the HAT = -trunk_pitch (rad; leaning forward is positive), so a forward
 *   pitch beyond the set angle speeds the phase (the legs walk ahead of the trunk), backward slows it.
 *   Velocity: v_est' = (v_hip - v_est) / tau_v, and the set angle leans further forward when slow:
 *     p_set = clamp(p_set0 + k_v (v_target - v_est) + k_vi E, p_set_min, p_set_max),
 *   E' = v_target - v_est (ours, beyond the seed: the integral removes the lasting speed error; E is
 *   held while p_set is at the limit the error pushes it past, and waits for a start gait:
 *   E' x (1 - w(s)) with the start gait's weight w below).
 *   Joint torques (right leg at s, left at s + 1/2):
 *     tau = clamp(K_p (theta_ref(s) - theta) + K_d (dtheta_ref/ds s' - theta'), -tau_max, tau_max).
 *
 * Beyond the seed (ours; the remedy of SIMBICON, Yin, Loken & van de Panne 2007, in its simplest
 * form), both off at zero gain. With w_side = the side's share of the vertical ground force:
 *   - the stance hips hold the HAT: tau_hip -= w_side (K_t (p - p_set) + D_t p');
 *   - an unloaded leg's hip tracks its thigh's angle in the world, not relative to the HAT:
 *     theta_ref_hip += c_w (1 - w_side) p (and its rate): Winter's hip angle from an upright HAT;
 *   - foot placement (SIMBICON's velocity feedback): an unloaded leg's hip flexes further the faster
 *     the hip moves beyond the target speed, theta_ref_hip += (1 - w_side) c_v (v_hip - v_target),
 *     so the swing foot lands ahead and brakes; slower than the target, it lands closer and the body
 *     vaults over it sooner. Acting every step, it is also what recovers from a push.
 *
 * Starting from standing (ours): a ramp c in [0, 1] (0 standing, 1 walking) sets the walking
 * amplitude a = 3 c^2 - 2 c^3 (smooth at both ends); c moves towards a goal (per run: 1 walk, 0
 * stand) at 1 / T_ramp. Everything that makes the gait grows with a out of a standing posture
 * theta_stand (both legs alike, feet flat) and lean p_stand:
 *   theta_ref = theta_stand + a (theta_ref,walk(s) - theta_stand), v_target -> a v_target,
 *   p_set0 -> p_stand + a (p_set0 - p_stand), the speed integral and swing-hip terms x a,
 *   s' = (rho + (1 - rho) a) r / T (rho: the share of the phase rate that does not wait for the
 *   amplitude; 0 while standing with the ramp at 0 and staying there, so the posture holds).
 * With a = 1 the walk is exactly the walk without the ramp. Started at the right toe-off's phase,
 * the growing amplitude lifts the right foot into its swing and, with a dorsiflexion bump of the
 * ankles (start_lean sin(pi c)), tips the body forward over the left foot: the centre of pressure
 * moves back first, the human anticipatory postural adjustment (Breniere, Do & Bouisset 1987;
 * Crenna & Frigo 1991).
 * Standing balance (the ankle strategy; weight 1 - a): the ankles' reference moves the body back
 * when the centre of mass is ahead of its standing place over the feet, and when moving forward:
 *   theta_ref,ankle -= (1 - a) (k_x (x_com - x_feet - x_off) + k_dx v_hip), x_feet the mean x of
 *   the feet's contact points and x_off the centre of mass's place in the standing posture.
 * A start gait (ours): from standing the joints track the walking gait plus a change Delta (Fourier
 * series of the same harmonics), whose weight w(s) is 1 up to the phase s_hold and falls to 0 by
 * s_fade (6 x^5 - 15 x^4 + 10 x^3 of x = (s_fade - s) / (s_fade - s_hold): smooth to the second
 * derivative, which the Jacobian's phase slopes read), of the absolute phase s (both legs alike):
 *   theta_ref,walk(s) -> theta_ref,walk(s) + w(s) Delta(s).
 * Off (w = 0) when s_fade <= s_hold.
 * PD joints alone do not stand: held at the standing posture the body tips forward at the ankles
 * within 4 s.
 *
 * The state is y = [x (model), z (bristle deflections), s, v_est, E, c].
 */
#ifndef GAITSIM_WALK_H
#define GAITSIM_WALK_H

#include "gaitsim_contact.h"

#define GS_WALK_HARMONICS 5
#define GS_WALK_NCOEF (1 + 2 * GS_WALK_HARMONICS)   /* C0, A1, B1, ..., A5, B5 */
#define GS_WALK_MAX_WATCH 8
#define GS_WALK_NSTATE 4  /* the controller's states after the system's: s, v_est, E, c */
#define GS_WALK_MAX_Y (2 * GS_MAX_Q + GS_MAX_CONTACTS + GS_WALK_NSTATE)

typedef struct gs_walk {
    gs_system system;                   /* the model with contact laws (and any passive joints) */
    double fourier[3][GS_WALK_NCOEF];   /* hip, knee, ankle: radians over the phase in cycles */
    double start_delta[3][GS_WALK_NCOEF];  /* Delta: the start gait's change, the same layout */
    double start_hold, start_fade;      /* s_hold, s_fade: absolute phases (cycles); off unless s_fade > s_hold */
    double period;                      /* s per cycle at relative rate 1 */
    int joint_q[6];                     /* coordinates of hip_r, knee_r, ankle_r, hip_l, knee_l, ankle_l */
    int joint_input[6];                 /* their torque inputs */
    double kp[3], kd[3], tau_max[3];    /* per joint (hip, knee, ankle): N m/rad, N m s/rad, N m */
    int pitch_q;                        /* the trunk pitch coordinate */
    int speed_u;                        /* state index of the forward velocity (hip_x rate) */
    double balance_gain;                /* k_b, per rad */
    double balance_rate_gain;           /* k_bd, per rad/s */
    double rate_min, rate_max;          /* relative phase-rate limits */
    double pitch_set0, pitch_set_min, pitch_set_max;  /* rad (forward lean positive) */
    double speed_target;                /* m/s */
    double speed_gain;                  /* k_v, rad per m/s */
    double speed_igain;                 /* k_vi, rad per m (of integrated speed error) */
    double speed_tau;                   /* s */
    double trunk_kp, trunk_kd;          /* K_t N m/rad, D_t N m s/rad */
    double swing_world;                 /* c_w, 0..1 */
    double placement_gain;              /* c_v, rad of swing-hip flexion per m/s above the target speed */
    double strike_window, strike_rate;  /* phase resetting: from this leg phase, cycles/s per load share */
    double stand[3];                    /* standing posture: hip, knee, ankle (rad), both legs */
    double pitch_stand;                 /* p_stand, rad forward: the set lean when standing */
    double ramp_s;                      /* T_ramp: s for the ramp c to go from 0 to 1 */
    double ramp_rate_floor;             /* rho */
    double start_lean;                  /* rad of ankle dorsiflexion at the middle of the ramp up */
    double stand_com_gain;              /* k_x, rad per m */
    double stand_speed_gain;            /* k_dx, rad per m/s */
    double stand_com_offset;            /* x_off, m */
    int com_point, nfeet_points, feet_point[4];  /* model points: the centre of mass, the feet's */
    double ramp_goal;                   /* per run: the ramp's goal, 1 walk, 0 stand */
    int contact_side[GS_MAX_CONTACTS];  /* 0: right foot, 1: left foot */
    /* Falls (event functions; the walk stops where one turns negative): */
    int hip_y_q;                        /* the hip height coordinate */
    double hip_min;                     /* m */
    double pitch_limit;                 /* rad, |p| beyond this is a fall */
    int nwatch;                         /* model points that must stay above the floor (knees, ...) */
    int watch_point[GS_WALK_MAX_WATCH];
    double phase_stop;                  /* cycles: the last event, phase_stop - s, ends a walk of so many steps */
    /* A push (per run, like phase_stop): a half-sine force pulse on the model's external-force input
     * (the HAT's centre of mass), F(t) = F_peak sin(pi (t - t0) / d) for t0 < t < t0 + d; its impulse
     * is 2 F_peak d / pi. Off when push_duration is 0 or push_input is -1. */
    int push_input;                     /* input index of the force's x component (y follows it) */
    double push_t0, push_duration;      /* s */
    double push_fx, push_fy;            /* N, the peak force */
} gs_walk;

/* The controller at state y, given the model inputs with the contact loads in them: the six joint
 * torques, the phase rate s' (cycles/s) and p_set. */
void gs_walk_control(const gs_walk *w, const double *y, const double *inputs, double *tau, double *phase_rate,
                     double *pitch_set);
/* The same, computing the contact loads itself (for output). */
void gs_walk_control_at(const gs_walk *w, const double *y, double *tau, double *phase_rate, double *pitch_set);
/* y' for y = [x, z, s, v_est, E, c]; returns 0 or the model's status. */
int gs_walk_rhs(const gs_walk *w, double t, const double *y, double *ydot);
/* dy'/dy (ny x ny, row-major) at y with y' = ydot, all analytic: the model and contact kinematics
 * (generated), the contact laws (contact.c) and the controller (walk.c, controller_slopes). Returns
 * 0 or the model's status. */
int gs_walk_jacobian(const gs_walk *w, double t, const double *y, const double *ydot, double *J);
/* Events, in this order: per contact its clearance (touchdown falling, lift-off rising), then the
 * fall margins: hip height above hip_min, pitch_limit - |p|, the height of each watched point; last
 * phase_stop - s. */
int gs_walk_nevents(const gs_walk *w);
void gs_walk_events(const gs_walk *w, const double *y, double *g);

#endif
