"""The README's example files, generated from the model: ``python -m hns_core.examples DIR``.

One movement, a slow head–neck flexion with a little trunk sway (absolute segment angles from the
upward vertical, degrees), written three ways:

* ``trial_angles.csv``: as Kinovea's angular-kinematics dialog exports it (en-US, quoted, time in
  integer milliseconds at 30 fps, angles in degrees without a unit in the header: give
  ``angle_unit``);
* ``trial_points.csv``: as Kinovea's Trajectory CSV exports four tracked landmarks (Hip, C7,
  Tragus, Vertex) of the default subject, facing right, calibrated in centimetres (not stated in
  the file, as Kinovea writes it);
* ``angles.json``: the JSON body of POST /v1/inverse-dynamics, 50 frames per second for 3 s.

Everything is computed here from a formula: nothing is copied from anywhere.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

from .subject import Subject

__all__ = ["movement_deg", "write_examples"]


def movement_deg(t: np.ndarray) -> np.ndarray:
    """θ1 (trunk), θ2 (neck), θ3 (head) in degrees at times ``t`` (s), ``(n, 3)``."""
    t = np.asarray(t, dtype=float)
    return np.column_stack([
        3.0 + 2.0 * np.sin(2 * np.pi * 0.3 * t),
        12.0 + 15.0 * np.sin(2 * np.pi * 0.5 * t - 0.4),
        10.0 + 25.0 * np.sin(2 * np.pi * 0.5 * t - 0.2) + 3.0 * np.sin(2 * np.pi * 1.3 * t),
    ])


def _angles_csv(fps: float = 30.0, seconds: float = 4.0) -> str:
    t = np.arange(round(fps * seconds)) / fps
    th = movement_deg(t)
    lines = ['"Time (ms)","Trunk","Neck","Head"']
    for ms, row in zip(np.rint(t * 1000).astype(int), th):
        lines.append(",".join([f'"{ms}"', *(f'"{v:.7g}"' for v in row)]))
    return "\r\n".join(lines) + "\r\n"


def _points_csv(fps: float = 30.0, seconds: float = 4.0) -> str:
    t = np.arange(round(fps * seconds)) / fps
    rad = np.radians(movement_deg(t))
    s = Subject.default()
    lengths_cm = [100 * seg.length for seg in s.segments]
    pts = [np.column_stack([np.full(t.size, 20.0), np.full(t.size, 90.0)])]  # the hip, 90 cm up
    for j in range(3):  # facing right: a forward tip moves the upper end toward +x
        pts.append(pts[-1] + lengths_cm[j] * np.column_stack([np.sin(rad[:, j]), np.cos(rad[:, j])]))
    names = ["Hip", "C7", "Tragus", "Vertex"]
    header = ['"Time"'] + [f'"{n}/0/{c}"' for n in names for c in ("X", "Y")]
    lines = [",".join(header)]
    for i, ms in enumerate(np.rint(t * 1000).astype(int)):
        lines.append(",".join([f'"{ms / 1000:g}"', *(f'"{p[i, c]:.5g}"' for p in pts for c in (0, 1))]))
    return "\r\n".join(lines) + "\r\n"


def _angles_json(fps: float = 50.0, seconds: float = 3.0) -> str:
    t = np.arange(round(fps * seconds)) / fps
    th = movement_deg(t)
    body = {"time": [round(float(x), 4) for x in t], "angle_unit": "deg",
            **{f"theta{j + 1}": [round(float(v), 4) for v in th[:, j]] for j in range(3)},
            "subject": {"height": 1.80, "mass": 82.0}}
    return json.dumps(body, separators=(",", ":")) + "\n"


def write_examples(folder: Path) -> list[Path]:
    folder.mkdir(parents=True, exist_ok=True)
    out = []
    for name, text in (("trial_angles.csv", _angles_csv()), ("trial_points.csv", _points_csv()),
                       ("angles.json", _angles_json())):
        path = folder / name
        path.write_bytes(text.encode("utf-8"))
        out.append(path)
    return out


if __name__ == "__main__":
    for p in write_examples(Path(sys.argv[1] if len(sys.argv) > 1 else "examples")):
        print(f"wrote {p}")
