"""Write a model as MuJoCo MJCF from the same run-time parameters (an independent engine).

MuJoCo works in 3-D with z up; our sagittal plane (x forward, y up) maps to its x-z plane, and a
counter-clockwise rotation about our z (out of the page) is a rotation about MuJoCo's -y. The tree,
masses, COMs and inertias come from the model's metadata and a parameter vector, so the cross-check
in tests/test_mujoco.py compares two engines, not two copies of one derivation. Contacts become
sites (no collision geometry): forces are applied there with mj_applyFT.
"""
from __future__ import annotations

from xml.sax.saxutils import quoteattr

import numpy as np

from .model import Model

_AXIS = "0 -1 0"  # our +z (counter-clockwise in the sagittal plane) in MuJoCo's frame


def _v(x: float, y: float) -> str:
    return f"{x!r} 0 {y!r}"


def to_mjcf(model: Model, params) -> str:
    p = {n: float(v) for n, v in zip(model.param_names, np.asarray(params, dtype=float))}
    segments = model.metadata["segments"]
    contacts_on: dict[str, list[str]] = {}
    for c in model.metadata["contacts"]:
        contacts_on.setdefault(c["segment"], []).append(c["name"])
    children: dict[str, list[dict]] = {}
    for seg in segments:
        children.setdefault(seg["parent"], []).append(seg)

    def body(seg: dict, indent: str) -> list[str]:
        s = seg["name"]
        if seg["parent"] == "ground":
            pos = _v(0.0, 0.0)
            x, y, pitch = seg["coordinates"]
            joints = [f'<joint name="{x}" type="slide" axis="1 0 0"/>',
                      f'<joint name="{y}" type="slide" axis="0 0 1"/>',
                      f'<joint name="{pitch}" type="hinge" axis="{_AXIS}"/>']
            tip = p[f"l_{s}"]  # drawn upwards
        else:
            if seg["attach"] == "point":
                pos = _v(p[f"joint_x_{s}"], p[f"joint_y_{s}"])
            elif seg["attach"] == "distal":
                pos = _v(0.0, -p[f"l_{seg['parent']}"])
            else:
                pos = _v(0.0, 0.0)
            joints = [f'<joint name="{seg["coordinates"][0]}" type="hinge" axis="{_AXIS}"/>']
            tip = -p[f"l_{s}"]
        inertia = p[f"I_{s}"]
        lines = [f'{indent}<body name="{s}" pos="{pos}">']
        lines += [f"{indent}  {j}" for j in joints]
        lines.append(f'{indent}  <inertial pos="{_v(p[f"com_x_{s}"], p[f"com_y_{s}"])}" mass="{p[f"m_{s}"]!r}" '
                     f'diaginertia="{inertia!r} {inertia!r} {inertia!r}"/>')
        if s.startswith("foot"):
            tip_pos = _v(p.get(f"metatarsal_{s[-1]}_x", 0.1), p.get(f"metatarsal_{s[-1]}_y", 0.0))
        else:
            tip_pos = _v(0.0, tip)
        lines.append(f'{indent}  <geom type="capsule" fromto="0 0 0 {tip_pos}" size="0.02" '
                     'contype="0" conaffinity="0"/>')
        for c in contacts_on.get(s, []):
            lines.append(f'{indent}  <site name="{c}" pos="{_v(p[f"{c}_x"], p[f"{c}_y"])}" '
                         f'size="{p[f"{c}_radius"]!r}"/>')
        for child in children.get(s, []):
            lines += body(child, indent + "  ")
        lines.append(f"{indent}</body>")
        return lines

    root = children["ground"][0]
    return "\n".join([
        f"<mujoco model={quoteattr(model.name)}>",
        '  <compiler angle="radian" inertiafromgeom="false"/>',
        f'  <option gravity="0 0 {-p["g"]!r}" timestep="0.001">',
        '    <flag contact="disable"/>',
        "  </option>",
        "  <worldbody>",
        *body(root, "    "),
        "  </worldbody>",
        "</mujoco>",
        "",
    ])
