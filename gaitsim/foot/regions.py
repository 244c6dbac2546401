"""Where the centre of pressure travels under the foot: heel, mid-foot, metatarsal heads, toes
(the seed's Fig. 9), from a foot recording's COP and ankle path."""
from __future__ import annotations

import numpy as np

from .recording import FootRecording, RecordingError


# Region boundaries along the foot, as horizontal distance of the COP ahead of the ankle marker
# when the foot is flat (ours; for a foot of about 27 cm: heel behind 2 cm, metatarsal heads at
# 10-16 cm, toes beyond 16 cm).
REGIONS = (("heel", -np.inf, 0.02), ("mid-foot", 0.02, 0.10), ("metatarsal", 0.10, 0.16), ("toe", 0.16, np.inf))


def cop_along_foot(rec: FootRecording) -> np.ndarray:
    """COP ahead of the ankle marker, along the foot (m): the horizontal offset divided by the
    cosine of the foot's tilt from its flat-foot angle (the median marker-line angle in mid-stance)."""
    if rec.cop_x_m is None:
        raise RecordingError(f"{rec.name}: no column 'cop_x_m' to segment")
    flat = np.median(rec.foot_angle_rad[len(rec.time_s) // 3: 2 * len(rec.time_s) // 3])
    return (rec.cop_x_m - rec.ankle_x_m) / np.cos(rec.foot_angle_rad - flat)


def cop_regions(rec: FootRecording, loaded_fraction: float = 0.1) -> dict[str, float]:
    """Share of the loaded stance (vertical force above loaded_fraction of body weight) that the COP
    spends in each region, by its position relative to the ankle marker along the foot."""
    along = cop_along_foot(rec)
    along = along[(rec.grf_y_N > loaded_fraction * 9.81 * rec.body_mass_kg) & np.isfinite(along)]
    return {name: float(np.mean((along >= lo) & (along < hi))) for name, lo, hi in REGIONS}


def regions_figure(recordings: list[FootRecording], path) -> list[dict]:
    """COP paths coloured by region, and the share per region, trials ordered by stance duration
    (shortest, i.e. fastest walking, last)."""
    from ..plots import save, use_agg

    plt = use_agg()
    order = sorted(recordings, key=lambda r: -r.duration_s)
    rows = [{"recording": r.name, "stance_s": r.duration_s, **cop_regions(r)} for r in order]
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(13, 4.5), gridspec_kw={"width_ratios": [1.3, 1]})
    colours = dict(zip([n for n, *_ in REGIONS], ("tab:red", "tab:orange", "tab:green", "tab:blue")))
    for i, r in enumerate(order):
        w = r.grf_y_N > 0.1 * 9.81 * r.body_mass_kg
        t = (r.time_s - r.time_s[0]) / r.duration_s
        along = cop_along_foot(r)
        for name, lo, hi in REGIONS:
            m = w & (along >= lo) & (along < hi)
            ax.plot(t[m], along[m] * 100, ".", color=colours[name], ms=4, label=name if i == 0 else None)
    ax.set(xlabel="fraction of stance", ylabel="COP ahead of the ankle marker, along the foot (cm)",
           title="COP path by foot region (all trials)")
    ax.legend(fontsize=8)
    bottom = np.zeros(len(rows))
    for name, *_ in REGIONS:
        share = np.array([row[name] for row in rows])
        bx.barh(range(len(rows)), share, left=bottom, color=colours[name], label=name)
        bottom += share
    bx.set_yticks(range(len(rows)), [f"{row['recording']} ({row['stance_s']:.2f} s)" for row in rows], fontsize=7)
    bx.invert_yaxis()  # first row (longest stance, slowest) at the top
    bx.set(xlabel="share of loaded stance", title="slow (long stance) at the top to fast")
    save(fig, path)
    return rows
