"""Heel pad load and compression from in-vivo heel strikes, and a volumetric sphere fitted to them.

Data: ../shared/data/baines-heel-strike (Baines, Schwab & van Soest 2018, PLOS ONE 13:e0197428),
subject 2: raw force-plate voltages at 3000 Hz and two tibia markers at 1293.5 Hz.

Load and compression are recovered as the authors' `getEnergyLossEstimates.m` does (ported here,
not re-invented; the steps are numbered as in that script):

1. Vertical gain from the 25.01 kg calibration trial: gain_z = 25.01 g / mean(Vz); x and y use
   62.5 N/V. Body weight is the mean Fz over the middle third of the standing trial.
2. Drift: each walking trial's forces are offset by the median of early samples (Fz, Fy: samples
   1-51; Fx: 250-300), since the amplifier was not reset between trials.
3. Impact: touchdown t0 is the last negative Fz before Fz first exceeds 100 N; the impact peak is
   the sample before the first negative dFz/dt after that.
4. Tibia frame: origin at the lower marker, axis through both markers (rotations psi about y and
   phi about x). The heel point H is fixed in that frame: the mean, over the window from 25 % of the
   impact peak to twice the peak time, of the centre of pressure expressed in the tibia frame.
5. H is tracked through the ground with the markers, and filtered with a 2nd-order Butterworth
   (Wn 0.15, forward-backward) over the contiguous visible stretch around touchdown.
6. Maximum deformation is reached where H's vertical velocity first turns non-negative after the
   impact peak (else where its acceleration turns non-positive).

Compression is z_H(t0) - z_H(t), positive into the ground. The window ends at maximum deformation,
as the authors' does: after it the load keeps rising towards body weight at nearly constant
compression and the foot rolls on, so these recordings hold the loading branch of the heel pad's
loop only. The recorded energy loss is therefore the authors' estimate, the work done on the heel
up to maximum deformation (vertical component), which the heel does not give back during impact.

The pad model is one volumetric sphere (Gonthier et al. 2004; DESIGN.md section 4), driven through
the recorded compression: F = k_v V(d; R) (1 + a d'), never tensile, the C law the simulations use.
It is fitted by full enumeration over a (k_v, a, R) grid followed by a bounded local least-squares
refinement (the seed's method).
"""
from __future__ import annotations

import csv
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..core.datafolder import RecordingError, data_dir

DATASET = "baines-heel-strike"
F_PLATE_HZ = 3000.0
F_OPTO_HZ = 1293.5  # the authors' value; the NDF header says 1300
GAIN_XY_N_PER_V = 62.5
CALIBRATION_KG = 25.01
G = 9.81
# Force-plate load cells in the plate (= Optotrak) frame, m; the plate is 0.400 x 0.600 m.
SENSOR_HALF_SPAN_X = 0.120
SENSOR_HALF_SPAN_Y = 0.200
PLATE_CENTRE = (0.200, 0.300)
PLATE_COLUMNS = ("ch1_x_V", "ch2_x_V", "ch3_y_V", "ch4_y_V", "ch5_z1_V", "ch6_z2_V", "ch7_z3_V", "ch8_z4_V")
MARKER_COLUMNS = ("m1_x_mm", "m1_y_mm", "m1_z_mm", "m2_x_mm", "m2_y_mm", "m2_z_mm")
# Subject 2's trial roles (authors' getRawDataStucture.m), restricted to the copied subset.
CALIBRATION_TRIALS = (2,)
BODY_WEIGHT_TRIALS = (4,)
NORMAL_TRIALS = (7, 8)
SLOW_TRIALS = (12, 13)


def _read_columns(path: Path, names: tuple[str, ...]) -> dict[str, np.ndarray]:
    """Named float columns of a CSV; empty cells read as NaN. Errors name the file and column."""
    if not path.is_file():
        raise RecordingError(f"{path}: file not found")
    try:
        with open(path, newline="", encoding="utf-8-sig") as fh:
            rows = _rows(path, csv.reader(fh), names)
    except UnicodeDecodeError as exc:
        raise RecordingError(f"{path}: not a text file in UTF-8 (byte {exc.start}: {exc.reason})") from None
    except csv.Error as exc:
        raise RecordingError(f"{path}: not a readable CSV file: {exc}") from None
    if not rows:
        raise RecordingError(f"{path}: no data rows")
    data = np.array(rows, dtype=float)
    return {n: data[:, k] for k, n in enumerate(names)}


def _rows(path: Path, reader, names: tuple[str, ...]) -> list[list[float]]:
    try:
        header = [h.strip() for h in next(reader)]
    except StopIteration:
        raise RecordingError(f"{path}: empty file") from None
    missing = [n for n in names if n not in header]
    if missing:
        raise RecordingError(f"{path}: missing column(s) {', '.join(missing)}")
    idx = [header.index(n) for n in names]
    rows = []
    for line_no, row in enumerate(reader, start=2):
        try:
            rows.append([float(row[i]) if row[i].strip() else math.nan for i in idx])
        except (ValueError, IndexError):
            bad = next((names[k] for k, i in enumerate(idx)
                        if i >= len(row) or not _is_number(row[i])), names[0])
            raise RecordingError(f"{path}: line {line_no}, column {bad}: not a number") from None
    return rows


def _is_number(text: str) -> bool:
    if not text.strip():
        return True
    try:
        float(text)
        return True
    except ValueError:
        return False


def _trial_path(root: Path, trial: int, kind: str) -> Path:
    return root / f"S02_TN{trial:06d}_{kind}.csv"


def read_plate(root: Path, trial: int) -> dict[str, np.ndarray]:
    """Raw voltages: x, y and the four vertical load cells z1..z4 (V)."""
    path = _trial_path(root, trial, "forceplate_raw")
    c = _read_columns(path, PLATE_COLUMNS)
    for name, v in c.items():
        if not np.all(np.isfinite(v)):
            raise RecordingError(f"{path}: column {name}: missing or non-finite samples")
    return {"x": c["ch1_x_V"] + c["ch2_x_V"], "y": c["ch3_y_V"] + c["ch4_y_V"],
            "z_cells": np.stack([c["ch5_z1_V"], c["ch6_z2_V"], c["ch7_z3_V"], c["ch8_z4_V"]], axis=1),
            "path": path}


def read_markers(root: Path, trial: int) -> tuple[np.ndarray, np.ndarray, Path]:
    """The two tibia markers (n, 3) each, in metres; NaN where not visible."""
    path = _trial_path(root, trial, "optotrak_markers_mm")
    c = _read_columns(path, MARKER_COLUMNS)
    m1 = np.stack([c["m1_x_mm"], c["m1_y_mm"], c["m1_z_mm"]], axis=1) / 1000.0
    m2 = np.stack([c["m2_x_mm"], c["m2_y_mm"], c["m2_z_mm"]], axis=1) / 1000.0
    finite = np.isfinite(m1).all(axis=1)
    if finite.any() and np.nanmax(np.abs(m1[finite])) < 0.005:
        raise RecordingError(f"{path}: column m1_z_mm: values below 5 mm everywhere; "
                             "positions must be in millimetres")
    return m1, m2, path


@dataclass
class Calibration:
    gain_z_n_per_v: float
    body_weight_n: float
    lower_marker_is_m2: bool  # the authors swap markers so that marker 1 is the lower one


def calibrate(root: Path | None = None) -> Calibration:
    root = Path(root) if root is not None else data_dir() / DATASET
    gains = [CALIBRATION_KG * G / float(np.mean(read_plate(root, n)["z_cells"].sum(axis=1)))
             for n in CALIBRATION_TRIALS]
    gain = float(np.mean(gains))
    weights = []
    for n in BODY_WEIGHT_TRIALS:
        fz = read_plate(root, n)["z_cells"].sum(axis=1) * gain
        m = len(fz)
        weights.append(float(np.mean(fz[round(m / 3) - 1:round(2 * m / 3)])))
    m1, m2, _ = read_markers(root, BODY_WEIGHT_TRIALS[0])
    lower_is_m2 = bool(np.nanmedian(m2[:, 2]) - np.nanmedian(m1[:, 2]) < 0)
    return Calibration(gain, float(np.mean(weights)), lower_is_m2)


@dataclass
class HeelStrike:
    """One heel strike: time from touchdown (s), vertical load (N), heel-pad compression (m)."""
    trial: int
    speed: str  # "normal" or "slow" (the authors' labels)
    time_s: np.ndarray
    force_n: np.ndarray
    compression_m: np.ndarray
    compression_rate_m_s: np.ndarray
    impact_peak_index: int
    max_compression_index: int
    heel_point_tibia_m: np.ndarray  # H in the tibia frame (authors' x_COP_p, y_COP_p, z_COP_p)
    notes: list[str] = field(default_factory=list)

    @property
    def label(self) -> str:
        return f"trial {self.trial} ({self.speed})"


def _impact_indices(fz: np.ndarray, where: str) -> tuple[int, int, int]:
    """Touchdown, 25 %-of-peak and impact-peak sample indices (step 3)."""
    above = np.nonzero(fz > 100.0)[0]
    if above.size == 0:
        raise RecordingError(f"{where}: vertical force never exceeds 100 N; no heel strike")
    i_slope = int(above[0])
    negative = np.nonzero(fz[:i_slope + 1] < 0.0)[0]
    if negative.size == 0:
        raise RecordingError(f"{where}: no unloaded samples before the heel strike (drift offset failed)")
    i0 = int(negative[-1])
    falling = np.nonzero(np.gradient(fz)[i_slope:] < 0.0)[0]
    if falling.size == 0:
        raise RecordingError(f"{where}: the vertical force never peaks after the heel strike")
    i_peak = i_slope + int(falling[0]) - 1
    i25 = int(np.nonzero(fz[:i_peak + 1] > 0.25 * fz[i_peak])[0][0])
    return i0, i25, i_peak


def _tibia_angles(m1: np.ndarray, m2: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rotations psi (about y) and phi (about x) of the lower-marker-to-upper-marker axis."""
    v = m2 - m1
    dist = np.linalg.norm(v, axis=1)
    psi = np.arcsin(v[:, 0] / dist)
    phi = np.sign(m1[:, 1] - m2[:, 1]) * np.arccos(np.clip(v[:, 2] / (dist * np.cos(psi)), -1.0, 1.0))
    return psi, phi


def _to_tibia(p1, psi, phi, cop_x, cop_y):
    """A ground point (COP, z = 0) in the tibia frame at the lower marker p1 (authors' x_p, y_p, z_p)."""
    x1, y1, z1 = p1[:, 0], p1[:, 1], p1[:, 2]
    cps, sps, cph, sph = np.cos(psi), np.sin(psi), np.cos(phi), np.sin(phi)
    xp = z1 * cph * sps - cps * (x1 - cop_x) - sps * sph * (y1 - cop_y)
    yp = -z1 * sph - cph * (y1 - cop_y)
    zp = cps * sph * (y1 - cop_y) - z1 * cph * cps - sps * (x1 - cop_x)
    return np.stack([xp, yp, zp], axis=1)


def _from_tibia(p1, psi, phi, h):
    """The global position of the tibia-fixed point h (authors' x_COP, y_COP, z_COP)."""
    xp, yp, zp = h
    cps, sps, cph, sph = np.cos(psi), np.sin(psi), np.cos(phi), np.sin(phi)
    x = p1[:, 0] + xp * cps + zp * sps
    y = p1[:, 1] + yp * cph - zp * cps * sph + xp * sph * sps
    z = p1[:, 2] + yp * sph + zp * cph * cps - xp * cph * sps
    return np.stack([x, y, z], axis=1)


def _visible_stretch(ok: np.ndarray, i: int, where: str) -> tuple[int, int]:
    if not ok[i]:
        raise RecordingError(f"{where}: the tibia markers are not visible at touchdown")
    lo = i
    while lo > 0 and ok[lo - 1]:
        lo -= 1
    hi = i
    while hi + 1 < len(ok) and ok[hi + 1]:
        hi += 1
    return lo, hi + 1


def vertical_load_cells(root: Path, trial: int, cal: Calibration) -> tuple[np.ndarray, list[str], str]:
    """The four vertical load-cell forces (n, 4) in N of a walking trial, drift removed (step 2)."""
    plate = read_plate(root, trial)
    cells = plate["z_cells"] * cal.gain_z_n_per_v
    early = cells[:51].sum(axis=1)  # MATLAB's 1:index_offset+1 with index_offset = 50
    notes = []
    if np.std(early) > 1.0:
        notes.append(f"early Fz samples are not only noise (std {np.std(early):.2f} N); drift offset uncertain")
    return cells - float(np.median(early)) / 4.0, notes, str(plate["path"])


def heel_strike(trial: int, cal: Calibration, root: Path | None = None) -> HeelStrike:
    from scipy.signal import butter, filtfilt

    root = Path(root) if root is not None else data_dir() / DATASET
    cells, notes, where = vertical_load_cells(root, trial, cal)
    fz = cells.sum(axis=1)
    i0, i25, i_peak = _impact_indices(fz, where)

    m1, m2, mpath = read_markers(root, trial)
    if cal.lower_marker_is_m2:
        m1, m2 = m2, m1
    t_plate = np.arange(1, len(fz) + 1) / F_PLATE_HZ
    t_opto = np.arange(1, len(m1) + 1) / F_OPTO_HZ
    psi, phi = _tibia_angles(m1, m2)
    with np.errstate(invalid="ignore", divide="ignore"):
        cop_x = PLATE_CENTRE[0] + (cells[:, 1] + cells[:, 2] - cells[:, 0] - cells[:, 3]) * SENSOR_HALF_SPAN_X / fz
        cop_y = PLATE_CENTRE[1] + (cells[:, 0] + cells[:, 1] - cells[:, 2] - cells[:, 3]) * SENSOR_HALF_SPAN_Y / fz

    # Step 4: H from the mean COP in the tibia frame over 25 % of peak .. twice the peak time.
    window = np.arange(i25, i_peak + (i_peak - i25) + 1)
    ok = np.isfinite(m1).all(axis=1) & np.isfinite(m2).all(axis=1)
    o0 = round((i0 + 1) * F_OPTO_HZ / F_PLATE_HZ) - 1
    lo, hi = _visible_stretch(ok, o0, str(mpath))
    tw = t_plate[window]
    if tw[-1] > t_opto[hi - 1] or tw[0] < t_opto[lo]:
        raise RecordingError(f"{mpath}: the tibia markers drop out during the impact window")
    interp = lambda a: np.interp(tw, t_opto[lo:hi], a[lo:hi])  # noqa: E731
    p1w = np.stack([interp(m1[:, k]) for k in range(3)], axis=1)
    h_local = _to_tibia(p1w, interp(psi), interp(phi), cop_x[window], cop_y[window]).mean(axis=0)

    # Step 5: track H, filter over the visible stretch.
    h_global = _from_tibia(m1[lo:hi], psi[lo:hi], phi[lo:hi], h_local)
    b, a = butter(2, 0.15)
    z_h = filtfilt(b, a, h_global[:, 2])
    zd = np.gradient(z_h, 1.0 / F_OPTO_HZ)
    zdd = np.gradient(zd, 1.0 / F_OPTO_HZ)
    f0 = o0 - lo
    fp = round((i_peak + 1) * F_OPTO_HZ / F_PLATE_HZ) - 1 - lo
    search = slice(fp, fp + 2 * (fp - f0) + 1)
    up = np.nonzero(zd[search] >= 0.0)[0]
    if up.size == 0:
        up = np.nonzero(zdd[search] <= 0.0)[0]
        notes.append("heel never stops sinking in the search window; maximum taken where it stops accelerating")
        if up.size == 0:
            raise RecordingError(f"{mpath}: cannot find the heel's maximum deformation")
    f_max = fp + int(up[0])
    compression_opto = z_h[f0] - z_h

    # On the plate clock, from touchdown to maximum deformation (the authors' window), plus as much
    # again afterwards, for the figure only (the foot then rolls on and H no longer measures the pad).
    i_max = round((f_max + lo + 1) * F_PLATE_HZ / F_OPTO_HZ) - 1
    i_last = min(i0 + 2 * (i_max - i0), int(np.searchsorted(t_plate, t_opto[hi - 1])) - 1)
    sl = slice(i0, i_last + 1)
    return HeelStrike(
        trial=trial, speed="normal" if trial in NORMAL_TRIALS else "slow",
        time_s=t_plate[sl] - t_plate[i0], force_n=fz[sl],
        compression_m=np.interp(t_plate[sl], t_opto[lo:hi], compression_opto),
        compression_rate_m_s=np.interp(t_plate[sl], t_opto[lo:hi], -zd),
        impact_peak_index=i_peak - i0, max_compression_index=i_max - i0,
        heel_point_tibia_m=h_local, notes=notes)


def load_heel_strikes(root: Path | None = None, trials=NORMAL_TRIALS + SLOW_TRIALS) -> tuple[Calibration, list[HeelStrike]]:
    root = Path(root) if root is not None else data_dir() / DATASET
    cal = calibrate(root)
    return cal, [heel_strike(n, cal, root) for n in trials]


# The enumeration grid and the refinement bounds (ours): a heel sphere a few centimetres in radius,
# stiffness spanning the DESIGN.md back-of-envelope 1e8 N/m^3 by two decades each way.
GRID = {"k_v": np.logspace(6.0, 10.0, 41), "a": np.linspace(0.0, 4.0, 21), "radius": np.linspace(0.01, 0.10, 19)}
BOUNDS = {"k_v": (1e5, 1e11), "a": (0.0, 10.0), "radius": (0.01, 0.10)}


@dataclass
class PadParameters:
    k_v: float     # N/m^3
    a: float       # s/m
    radius: float  # m

    def force(self, compression_m, rate_m_s) -> np.ndarray:
        """The C volumetric law (the one simulations use), driven through a compression history."""
        from .._sim import volumetric_force
        return volumetric_force(self.radius, compression_m, rate_m_s, self.k_v, self.a)


def loading_branch(h: HeelStrike) -> slice:
    return slice(0, h.max_compression_index + 1)


def _stack(strikes: list[HeelStrike]):
    parts = [(h.compression_m[loading_branch(h)], h.compression_rate_m_s[loading_branch(h)],
              h.force_n[loading_branch(h)]) for h in strikes]
    return [np.concatenate(x) for x in zip(*parts)]


def enumerate_grid(strikes: list[HeelStrike], grid: dict | None = None) -> tuple[PadParameters, np.ndarray]:
    """RMS force error at every (radius, a, k_v) of the grid, and its best point.

    The force is linear in k_v once (radius, a) fix the shape, so each (radius, a) costs one C pass
    and all k_v follow from it; every grid point's error is still evaluated."""
    grid = grid or GRID
    d, r, f = _stack(strikes)
    k = np.asarray(grid["k_v"], dtype=float)
    err = np.empty((len(grid["radius"]), len(grid["a"]), len(k)))
    for i, radius in enumerate(grid["radius"]):
        for j, a in enumerate(grid["a"]):
            shape = PadParameters(1.0, float(a), float(radius)).force(d, r)
            err[i, j] = np.sqrt(np.mean((shape[None, :] * k[:, None] - f[None, :]) ** 2, axis=1))
    i, j, m = np.unravel_index(int(np.argmin(err)), err.shape)
    return PadParameters(float(k[m]), float(grid["a"][j]), float(grid["radius"][i])), err


def refine(strikes: list[HeelStrike], start: PadParameters) -> PadParameters:
    """Bounded least squares from the best grid point, in log10 k_v, a and radius."""
    from scipy.optimize import least_squares

    d, r, f = _stack(strikes)
    lo = [math.log10(BOUNDS["k_v"][0]), BOUNDS["a"][0], BOUNDS["radius"][0]]
    hi = [math.log10(BOUNDS["k_v"][1]), BOUNDS["a"][1], BOUNDS["radius"][1]]

    def residual(x):
        return PadParameters(10.0 ** x[0], x[1], x[2]).force(d, r) - f

    x0 = np.clip([math.log10(start.k_v), start.a, start.radius], lo, hi)
    sol = least_squares(residual, x0, bounds=(lo, hi), x_scale=[0.1, 0.1, 0.005])
    return PadParameters(10.0 ** sol.x[0], float(sol.x[1]), float(sol.x[2]))


def loop_energy(params: PadParameters, h: HeelStrike) -> dict:
    """The recorded and simulated work (J) of one heel strike.

    Recorded: work done on the heel from touchdown to maximum deformation (Baines et al.'s estimate
    of the energy absorbed; no unloading is recorded). Simulated: the sphere is driven along the
    recorded loading branch, then unloaded back along the same path at the same speeds (ours), so
    its loop closes and its loss is the loop's area."""
    from scipy.integrate import trapezoid

    sl = loading_branch(h)
    d, r, f = h.compression_m[sl], h.compression_rate_m_s[sl], h.force_n[sl]
    f_load = params.force(d, r)
    f_unload = params.force(d[::-1], -r[::-1])
    work_in = float(trapezoid(f_load, d))
    returned = float(-trapezoid(f_unload, d[::-1]))
    return {"recorded_work_J": float(trapezoid(f, d)), "simulated_work_in_J": work_in,
            "simulated_returned_J": returned, "simulated_loss_J": work_in - returned,
            "simulated_loss_pct": 100.0 * (work_in - returned) / work_in if work_in > 0 else math.nan}


@dataclass
class HeelPadFit:
    params: PadParameters
    grid_best: PadParameters
    body_weight_n: float
    rows: list[dict]
    heldout: dict
    fit_s: float
    grid_points: int

    def at_bounds(self) -> list[str]:
        """Parameters the refinement left on a bound: the data want more than the sphere allows."""
        out = []
        for name, (lo, hi) in BOUNDS.items():
            v = getattr(self.params, name)
            if v <= lo * (1 + 1e-6) or v >= hi * (1 - 1e-6):
                out.append(f"{name} = {v:.4g} at its bound [{lo:g}, {hi:g}]")
        return out


def _rms(x) -> float:
    return float(np.sqrt(np.mean(np.square(x))))


def fit(strikes: list[HeelStrike], body_weight_n: float, grid: dict | None = None) -> HeelPadFit:
    """Grid enumeration then local refinement, jointly over all strikes; plus a held-out check
    (fit on the normal-speed strikes, report on the slow ones)."""
    import time

    t0 = time.perf_counter()
    best, err = enumerate_grid(strikes, grid)
    params = refine(strikes, best)
    fit_s = time.perf_counter() - t0
    rows = []
    for h in strikes:
        sl = loading_branch(h)
        sim = params.force(h.compression_m[sl], h.compression_rate_m_s[sl])
        rows.append({"trial": h.trial, "speed": h.speed,
                     "impact_peak_N": float(h.force_n[h.impact_peak_index]),
                     "max_compression_mm": 1e3 * float(h.compression_m[h.max_compression_index]),
                     "time_to_max_compression_ms": 1e3 * float(h.time_s[h.max_compression_index]),
                     "rmse_pct_bw": 100.0 * _rms(sim - h.force_n[sl]) / body_weight_n,
                     **loop_energy(params, h)})
    normal = [h for h in strikes if h.speed == "normal"]
    slow = [h for h in strikes if h.speed == "slow"]
    heldout = {}
    if normal and slow:
        p_normal = refine(normal, enumerate_grid(normal, grid)[0])
        d, r, f = _stack(slow)
        heldout = {"fit_on": "normal", "report_on": "slow", "params": p_normal.__dict__,
                   "rmse_pct_bw": 100.0 * _rms(p_normal.force(d, r) - f) / body_weight_n}
    return HeelPadFit(params, best, body_weight_n, rows, heldout, fit_s, int(err.size))


def report(result: HeelPadFit) -> str:
    p, g = result.params, result.grid_best
    lines = [
        f"heel pad: one volumetric sphere fitted to {len(result.rows)} in-vivo heel strikes "
        f"({DATASET}, subject 2; body weight {result.body_weight_n:.0f} N)",
        f"  grid ({result.grid_points} points) best: k_v {g.k_v:.3g} N/m^3, a {g.a:.2f} s/m, R {1e3 * g.radius:.0f} mm",
        f"  refined: k_v {p.k_v:.3g} N/m^3, a {p.a:.2f} s/m, R {1e3 * p.radius:.1f} mm   (fit {result.fit_s:.2f} s)",
        *[f"  note: {b}" for b in result.at_bounds()],
        "",
        f"  {'trial':<14}{'peak N':>8}{'max mm':>8}{'to max ms':>10}{'RMSE %BW':>10}"
        f"{'rec. J':>8}{'sim. J':>8}{'sim. loss':>11}",
    ]
    for r in result.rows:
        lines.append(f"  {r['trial']:>3} {r['speed']:<10}{r['impact_peak_N']:8.0f}{r['max_compression_mm']:8.1f}"
                     f"{r['time_to_max_compression_ms']:10.1f}{r['rmse_pct_bw']:10.1f}{r['recorded_work_J']:8.2f}"
                     f"{r['simulated_work_in_J']:8.2f}{r['simulated_loss_pct']:10.0f}%")
    if result.heldout:
        lines.append(f"  held out: fitted on normal-speed strikes, slow-speed RMSE {result.heldout['rmse_pct_bw']:.1f} % BW")
    lines += ["  rec. J: work done on the heel to maximum deformation (Baines et al.'s absorbed-energy estimate);",
              "  sim. J and loss: the sphere loaded along the recorded path and unloaded back along it."]
    return "\n".join(lines)


def figure(result: HeelPadFit, strikes: list[HeelStrike], path) -> None:
    """Load against compression (the seed's Fig. 4) and load against time, recorded and simulated."""
    from ..plots import save, use_agg

    use_agg()
    import matplotlib.pyplot as plt

    fig, (ax_loop, ax_time) = plt.subplots(1, 2, figsize=(12, 4.5))
    for k, h in enumerate(strikes):
        colour = f"C{k}"
        sl = loading_branch(h)
        d, r = h.compression_m[sl], h.compression_rate_m_s[sl]
        ax_loop.plot(1e3 * d, h.force_n[sl], color=colour, lw=2, label=f"recorded, {h.label}")
        ax_loop.plot(1e3 * h.compression_m[sl.stop - 1:], h.force_n[sl.stop - 1:], color=colour, lw=0.8, ls=":")
        ax_loop.plot(1e3 * np.concatenate([d, d[::-1]]),
                     np.concatenate([result.params.force(d, r), result.params.force(d[::-1], -r[::-1])]),
                     color=colour, ls="--", lw=1)
        ax_time.plot(1e3 * h.time_s, h.force_n, color=colour, lw=2, label=h.label)
        ax_time.plot(1e3 * h.time_s[sl], result.params.force(d, r), color=colour, ls="--", lw=1)
        ax_time.axvline(1e3 * h.time_s[h.max_compression_index], color=colour, lw=0.5)
    ax_loop.plot([], [], "k--", lw=1, label="volumetric sphere (loaded, then unloaded along the same path)")
    ax_loop.set(xlabel="heel pad compression (mm)", ylabel="vertical load (N)",
                title="Heel pad: load against compression")
    ax_loop.legend(fontsize=7)
    ax_time.set(xlabel="time from touchdown (ms)", ylabel="vertical load (N)",
                title="recorded (solid), sphere (dashed); thin line: maximum deformation")
    ax_time.legend(fontsize=7)
    fig.suptitle(f"{DATASET} (Baines et al. 2018), subject 2", fontsize=9)
    save(fig, path)
