"""Driven-foot models with prescribed kinematics: the foot follows a recorded stance, the contact
laws make the ground reaction.

The ankle position and the foot angle of a recording (gaitsim.foot.recording) are smoothed and
differentiated with a cubic smoothing spline whose smoothing is chosen by generalized
cross-validation (scipy.interpolate.make_smoothing_spline), giving the state of a generated
floating-foot model (foot_rigid2: heel and metatarsal spheres; foot_rigid3: plus a mid-foot
sphere; foot_toe: a toe segment on a spring-damper MTP joint, its angle integrated in C along the
stance). Its contact kinematics and the C contact laws (gaitsim.core.contact) give the force of
every sphere; summed, they are compared with the recorded ground reaction and centre of pressure.

Fitting (DrivenFoot.fit) adjusts, within bounds, each sphere's stiffness, one damping, the friction
coefficient and small geometry: each sphere's position (within 2 cm of the start) in the frame of
the recorded ankle point and heel-to-metatarsal marker line. The start places the model's default
sole level, 3 mm into the floor, at the instant of peak load. Prescribed kinematics amplify marker
noise into force error; gaitsim.foot.eiv estimates the kinematics with the physics instead.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
from scipy.interpolate import make_smoothing_spline
from scipy.optimize import least_squares

from ..core.contact import ContactSystem, load_settings
from ..core.model import load_model
from .recording import FootRecording

FOOT_MODELS = ("foot_rigid2", "foot_rigid3", "foot_toe")
HINDFOOT = ("heel", "midfoot", "metatarsal")  # spheres on the driven segment; others ride the toes
TOE_JOINT = {"stiffness": 20.0, "damping": 0.05}  # MTP spring-damper, N m/rad and N m s/rad (ours)
G = 9.81
LOADED_FRACTION = 0.1  # COP is compared where the vertical force exceeds this share of body weight
PAD_LIMITS_M = {"heel": 0.010, "metatarsal": 0.007}  # Cavanagh 1999; shared/DESIGN.md section 4
GEOMETRY_BOUND_M = 0.02
STATIC_EXCESS = 0.1  # mu_s = mu + STATIC_EXCESS: one fitted friction coefficient sets both



_SPLINES: dict[bytes, list] = {}  # by a digest of the kinematics: a fit evaluates each stance hundreds of times


def base_splines(rec: FootRecording):
    """Smoothing splines of ankle x, ankle y and foot angle against time, in the frame of the ground
    (a treadmill belt's, if the recording gives its velocity)."""
    import hashlib

    t = rec.time_s
    x = rec.ankle_x_m - rec.ground_velocity_x_m_s * (t - t[0])
    signals = (x, rec.ankle_y_m, rec.foot_angle_rad)
    key = hashlib.sha1(b"".join(np.ascontiguousarray(v, dtype=float).tobytes() for v in (t, *signals))).digest()
    if key not in _SPLINES:
        if len(_SPLINES) > 256:
            _SPLINES.clear()
        # smoothing by generalized cross-validation
        _SPLINES[key] = [_smoothing_spline(t, signal) for signal in signals]
    return _SPLINES[key]


def _smoothing_spline(t: np.ndarray, signal: np.ndarray):
    """make_smoothing_spline of the signal less its mean, the mean added back to the coefficients
    (B-splines sum to one): the solve's round-off then scales with the signal's variation, not with
    its distance from the origin (an ankle 1 m along the lab at rest otherwise moved at 1e-10 m/s,
    enough for the steep Coulomb law near zero slip to push with a few 1e-4 N)."""
    mean = float(np.mean(signal))
    sp = make_smoothing_spline(t, signal - mean)
    sp.c = sp.c + mean
    return sp


def foot_states(rec: FootRecording) -> np.ndarray:
    """(n, 6) states [ankle_x, ankle_y, foot_angle, and their rates] of the driven hindfoot."""
    t = rec.time_s
    splines = base_splines(rec)
    return np.column_stack([sp(t) for sp in splines] + [sp.derivative()(t) for sp in splines])


@dataclass
class FootParameters:
    """What a fit adjusts, by name. Stiffness per sphere (k for impact, k_v for volumetric)."""
    stiffness: dict[str, float]
    damping: float  # c_max (impact, N s/m) or a (volumetric, s/m)
    mu: float  # dynamic friction coefficient; static = mu + 0.1
    dx: dict[str, float]  # sphere position offsets from the model's defaults, in the frame of the
    dy: dict[str, float]  # recorded ankle marker and heel-to-metatarsal marker line, m

    def vector(self, names) -> np.ndarray:
        return np.array([*(self.stiffness[n] for n in names), self.damping, self.mu,
                         *(self.dx[n] for n in names), *(self.dy[n] for n in names)])

    @classmethod
    def from_vector(cls, v, names) -> "FootParameters":
        n = len(names)
        return cls(dict(zip(names, v[:n])), float(v[n]), float(v[n + 1]), dict(zip(names, v[n + 2:2 * n + 2])),
                   dict(zip(names, v[2 * n + 2:3 * n + 2])))


@dataclass
class FootFitResult:
    model: str
    normal: str
    parameters: FootParameters
    recordings: list[str]
    normal_rmse_pct_bw: float
    friction_rmse_pct_bw: float
    cop_rmse_cm: float
    peak_compression_mm: dict[str, float]
    fit_s: float
    success: bool
    message: str
    cost: float = float("nan")  # least-squares cost at the solution
    traces: list = field(default_factory=list, repr=False)  # per recording: dict of simulated signals


class DrivenFoot:
    """A foot model driven through recordings, with one normal law and Coulomb or bristle friction.

    Bristle friction has a deflection state per sphere: it is integrated along the stance in C
    (gs_bristle_along: backward Euler on a 1 ms grid, slip and normal force linear between
    samples), starting undeflected, and fed back to the C laws with the foot states."""

    def __init__(self, model: str = "foot_rigid2", normal: str = "volumetric", settings: dict | None = None,
                 friction: str = "coulomb"):
        if model not in FOOT_MODELS:
            raise ValueError(f"foot model must be one of {FOOT_MODELS}, got {model!r}")
        if friction not in ("coulomb", "bristle"):
            raise ValueError(f"friction must be 'coulomb' or 'bristle', got {friction!r}")
        self.friction = friction
        self.model = load_model(model)
        self.normal = normal
        self.settings = settings or load_settings()
        self.contacts = self.model.contact_names
        self.base_params = self.model.default_parameters()
        self.has_toes = "mtp" in self.model.coordinate_names

    def defaults(self) -> FootParameters:
        key = "k" if self.normal == "impact" else "k_v"
        damping = self.settings[self.normal]["c_max" if self.normal == "impact" else "a"]
        zero = {c: 0.0 for c in self.contacts}
        return FootParameters({c: self.settings[self.normal][key] for c in self.contacts}, damping,
                              self.settings["coulomb"]["mu_d"], dict(zero), dict(zero))

    def initial_guess(self, recordings: list[FootRecording]) -> FootParameters:
        """Defaults, with the default sole level and its lowest sphere 3 mm into the floor at the
        instant of peak vertical force of the first stance. (Markers sit on skin, above bones:
        the recorded ankle is not the joint and the marker line is not the sole.)"""
        fp = self.defaults()
        rec = recordings[0]
        y = foot_states(rec)[int(np.argmax(rec.grf_y_N))]
        phi = y[2]  # the marker line's angle when the sole is taken to be level
        c, s = np.cos(-phi), np.sin(-phi)
        hind = [n for n in self.contacts if n in HINDFOOT]
        radii = np.array([self.base_params[f"{n}_radius"] for n in hind])
        default = np.array([[self.base_params[f"{n}_x"], self.base_params[f"{n}_y"]] for n in hind])
        # Sphere positions in the marker frame that put the default sole level in the world.
        rotated = default @ np.array([[c, s], [-s, c]])
        world_y = y[1] + rotated @ np.array([np.sin(phi), np.cos(phi)])
        lift = -(world_y - radii).min() - 0.003  # move the sole down so the lowest sphere is 3 mm in
        shift = lift * np.array([np.sin(phi), np.cos(phi)])  # world vertical, in the marker frame
        for i, n in enumerate(hind):
            fp.dx[n] = float(rotated[i, 0] + shift[0] - default[i, 0])
            fp.dy[n] = float(rotated[i, 1] + shift[1] - default[i, 1])
        return fp

    def _system(self, fp: FootParameters, mtp_stiffness: float | None = None, law: dict | None = None) -> ContactSystem:
        """The contact system of these parameters; mtp_stiffness (N m/rad) replaces TOE_JOINT's; law:
        fields of the normal law's table set for every sphere (its options, e.g. rolling_arm)."""
        moved = {f"{c}_x": self.base_params[f"{c}_x"] + fp.dx[c] for c in self.contacts}
        moved.update({f"{c}_y": self.base_params[f"{c}_y"] + fp.dy[c] for c in self.contacts})
        if self.has_toes:  # the MTP joint sits at the metatarsal sphere's centre and moves with it
            moved["joint_x_toe"] = self.base_params["joint_x_toe"] + fp.dx["metatarsal"]
            moved["joint_y_toe"] = self.base_params["joint_y_toe"] + fp.dy["metatarsal"]
        p = self.base_params.replace(**moved)
        settings = {k: dict(v) for k, v in self.settings.items()}
        settings[self.normal]["c_max" if self.normal == "impact" else "a"] = fp.damping
        settings[self.normal].update(law or {})
        for table in ("coulomb", "bristle"):
            settings[table]["mu_d"], settings[table]["mu_s"] = fp.mu, fp.mu + STATIC_EXCESS
        key = "k" if self.normal == "impact" else "k_v"
        settings["passive_joints"] = dict(TOE_JOINT)  # the MTP spring-damper; rigid feet have no joints
        if mtp_stiffness is not None:
            settings["passive_joints"]["stiffness"] = float(mtp_stiffness)
        return ContactSystem(self.model, p, self.normal, self.friction, settings, passive_joints=self.has_toes,
                             per_contact={c: {key: fp.stiffness[c]} for c in self.contacts})

    def _bristle_states(self, system: ContactSystem, t: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Deflections z (n, ncontact) along the stance for the given foot states."""
        from .. import _sim

        nc = len(self.contacts)
        probe = system.contact_outputs(np.hstack([y, np.zeros((len(t), nc))]))
        slip, fn = probe["slip"], probe["normal_force"]
        b = system.settings["bristle"]
        return np.column_stack([_sim.bristle_along(b, t, slip[:, c], fn[:, c]) for c in range(nc)])

    def _with_toes(self, rec: FootRecording, system: ContactSystem, base: np.ndarray) -> np.ndarray:
        """System states (n, ny) along the stance: the hindfoot as recorded, the toe angle (and any
        bristle deflections) integrated in C by our Rosenbrock-W integrator in its driven mode
        (gs_driven: the MTP row of M u' = f with the hindfoot's accelerations prescribed), starting
        at rest and undeflected.
        The hindfoot's path is sampled from its smoothing splines every millisecond."""
        m = self.model
        splines = base_splines(rec)
        t = rec.time_s
        grid = np.linspace(t[0], t[-1], max(2, int(np.ceil((t[-1] - t[0]) / 1e-3)) + 1))
        i = m.coordinate_names.index("mtp")
        q, u, a = (np.zeros((len(grid), m.nq)) for _ in range(3))
        for j, sp in enumerate(splines):
            k = j if j < i else j + 1  # the spline order skips the toe
            q[:, k], u[:, k], a[:, k] = sp(grid), sp.derivative()(grid), sp.derivative(2)(grid)
        y0 = np.zeros(2 + system.kernel.nz)
        full, stats, _ = system.kernel.integrate_driven([i], grid, q, u, a, y0, t, rtol=1e-6, atol=1e-8)
        if stats["status"] != 0:
            raise RuntimeError(f"{rec.name}: the toe did not integrate: {stats['message']}")
        return full

    def simulate(self, rec: FootRecording, fp: FootParameters, states: np.ndarray | None = None) -> dict:
        """Ground reaction, COP and per-sphere compression for the recording's motion."""
        y = foot_states(rec) if states is None else states.copy()
        system = self._system(fp)
        if self.has_toes:
            y = self._with_toes(rec, system, y)
        elif self.friction == "bristle":
            y = np.hstack([y, self._bristle_states(system, rec.time_s, y)])
        out = system.contact_outputs(y)
        grf = system.ground_reaction(y, out)
        cop = grf["cop_x"] + rec.ground_velocity_x_m_s * (rec.time_s - rec.time_s[0])  # back to the recording's frame
        return {"grf_x_N": grf["fx"], "grf_y_N": grf["fy"], "cop_x_m": cop, "penetration_m": out["penetration"]}

    def residuals(self, rec, sim, limits: bool) -> np.ndarray:
        weight = rec.body_mass_kg * G
        r = [(sim["grf_y_N"] - rec.grf_y_N) / weight, (sim["grf_x_N"] - rec.grf_x_N) / weight]
        if rec.cop_x_m is not None:
            loaded = (rec.grf_y_N > LOADED_FRACTION * weight) & np.isfinite(rec.cop_x_m)
            # 1 cm of COP error at 1 body weight counts as 1 % BW of force error.
            cop_err = np.where(loaded & np.isfinite(sim["cop_x_m"]), sim["cop_x_m"] - rec.cop_x_m, 0.0)
            cop_err = np.where(loaded & ~np.isfinite(sim["cop_x_m"]), 0.1, cop_err)
            r.append(cop_err * rec.grf_y_N / weight)
        if limits:
            peaks = sim["penetration_m"].max(axis=0)
            r.append(np.array([10.0 * max(0.0, peaks[i] - PAD_LIMITS_M.get(c, np.inf))
                               for i, c in enumerate(self.contacts)]))
        return np.concatenate(r)

    def fit(self, recordings: list[FootRecording], limits: bool = False, start: FootParameters | None = None,
            max_nfev: int = 400, geometry: bool = True) -> FootFitResult:
        """Least squares over all given stances jointly (pass one stance to fit it alone).

        geometry=False holds the sphere positions at the start's and fits the laws alone."""
        names = self.contacts
        states = [foot_states(r) for r in recordings]
        if start is None:
            # The cost is flat where spheres are off the floor and the stance kinematics come from
            # skin markers: start from the levelled default sole at several heights, keep the best.
            base = self.initial_guess(recordings)
            starts = [FootParameters(base.stiffness, base.damping, base.mu, dict(base.dx),
                                     {n: v + lift for n, v in base.dy.items()}) for lift in (0.0, -0.01, 0.01, 0.02)]
            fits = [self.fit(recordings, limits, s, max_nfev, geometry) for s in starts]
            best = min(fits, key=lambda f: f.cost)
            best.fit_s = sum(f.fit_s for f in fits)
            return best
        x0 = start.vector(names)
        # Stiffness and damping are fitted on a log scale (they span decades); the rest linearly.
        n = len(names)
        log_idx = list(range(n + 1))
        z0 = x0.copy()
        z0[log_idx] = np.log(x0[log_idx])
        bound = GEOMETRY_BOUND_M if geometry else 1e-12  # least_squares wants lo < hi
        lo = np.concatenate([z0[:n + 1] - np.log(100.0), [0.05], z0[n + 2:] - bound])
        hi = np.concatenate([z0[:n + 1] + np.log(100.0), [1.5], z0[n + 2:] + bound])
        z0 = np.clip(z0, lo, hi)

        def unpack(z):
            x = z.copy()
            x[log_idx] = np.exp(z[log_idx])
            return FootParameters.from_vector(x, names)

        def fun(z):
            fp = unpack(z)
            return np.concatenate([self.residuals(r, self.simulate(r, fp, s), limits)
                                   for r, s in zip(recordings, states)])

        start_t = time.perf_counter()
        sol = least_squares(fun, z0, bounds=(lo, hi), x_scale="jac", max_nfev=max_nfev)
        fit_s = time.perf_counter() - start_t
        fp = unpack(sol.x)
        result = self.report(recordings, fp, fit_s, bool(sol.success), str(sol.message), states)
        result.cost = float(sol.cost)
        return result

    def report(self, recordings, fp, fit_s=0.0, success=True, message="", states=None) -> FootFitResult:
        states = states or [foot_states(r) for r in recordings]
        sims = [self.simulate(r, fp, s) for r, s in zip(recordings, states)]
        errors = [stance_errors(r, sim) for r, sim in zip(recordings, sims)]
        peaks = {c: max(1000 * float(sim["penetration_m"][:, i].max()) for sim in sims)
                 for i, c in enumerate(self.contacts)}
        fy, fx, cop = (pooled_rms([e[k] for e in errors]) for k in range(3))
        return FootFitResult(self.model.name, self.normal, fp, [r.name for r in recordings], 100 * fy,
                             100 * fx, 100 * cop, peaks, fit_s, success, message, traces=sims)


def stance_errors(rec: FootRecording, sim: dict) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Normal and friction force errors (body weights) and COP errors (m, loaded samples only)."""
    w = rec.body_mass_kg * G
    cop = np.array([])
    if rec.cop_x_m is not None:
        loaded = (rec.grf_y_N > LOADED_FRACTION * w) & np.isfinite(rec.cop_x_m)
        cop = (sim["cop_x_m"] - rec.cop_x_m)[loaded]
    return (sim["grf_y_N"] - rec.grf_y_N) / w, (sim["grf_x_N"] - rec.grf_x_N) / w, cop


def pooled_rms(parts: list[np.ndarray]) -> float:
    """Root mean square over the finite values of all parts (NaN if there are none)."""
    values = np.concatenate(parts) if parts else np.array([])
    values = values[np.isfinite(values)]
    return float(np.sqrt(np.mean(values**2))) if values.size else float("nan")


def held_out(foot: DrivenFoot, stances: list[FootRecording], limits: bool = True) -> dict:
    """Leave one stance out: fit on the others jointly, report on the one left out; the RMSEs pool
    the held-out samples of every fold. Needs at least two stances."""
    if len(stances) < 2:
        raise ValueError("held-out validation needs at least two stances of a subject")
    errors, peaks = [], {c: 0.0 for c in foot.contacts}
    for i, test in enumerate(stances):
        fit = foot.fit([s for j, s in enumerate(stances) if j != i], limits=limits)
        rep = foot.report([test], fit.parameters)
        errors.append(stance_errors(test, rep.traces[0]))
        for c, v in rep.peak_compression_mm.items():
            peaks[c] = max(peaks[c], v)
    fy, fx, cop = (pooled_rms([e[k] for e in errors]) for k in range(3))
    return {"heldout_normal_rmse_pct_bw": 100 * fy, "heldout_friction_rmse_pct_bw": 100 * fx,
            "heldout_cop_rmse_cm": 100 * cop, "peak_heel_compression_mm": peaks.get("heel", float("nan")),
            "peak_meta_compression_mm": peaks.get("metatarsal", float("nan")), "folds": len(stances)}


def figure(result: FootFitResult, recordings: list[FootRecording], path) -> None:
    from ..plots import save, use_agg

    plt = use_agg()
    fig, axes = plt.subplots(3, len(recordings), figsize=(5 * len(recordings), 8), squeeze=False, sharex="col")
    for j, (rec, sim) in enumerate(zip(recordings, result.traces)):
        w = rec.body_mass_kg * G
        t = rec.time_s - rec.time_s[0]
        for i, (key, label, scale) in enumerate((("grf_y_N", "normal force (BW)", 1 / w),
                                                  ("grf_x_N", "friction force (BW)", 1 / w),
                                                  ("cop_x_m", "COP x (m)", 1.0))):
            ax = axes[i, j]
            if key == "cop_x_m" and rec.cop_x_m is None:
                continue
            ax.plot(t, getattr(rec, key) * scale, "k", label="recorded")
            ax.plot(t, sim[key] * scale, "r--", label="simulated")
            ax.set_ylabel(label)
        axes[0, j].set_title(rec.name, fontsize=9)
        axes[-1, j].set_xlabel("time in stance (s)")
    axes[0, 0].legend(fontsize=8)
    fig.suptitle(f"{result.model}, {result.normal} contact: normal RMSE {result.normal_rmse_pct_bw:.1f} % BW, "
                 f"friction {result.friction_rmse_pct_bw:.1f} % BW, COP {result.cop_rmse_cm:.1f} cm", fontsize=10)
    save(fig, path)
