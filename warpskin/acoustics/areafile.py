"""The area-function file: one tract shape, or a sequence of shapes over time (JSON, SI units).

::

    {
      "format": "warpskin-areas",
      "version": 1,
      "units": {"time": "s", "length": "m", "area": "m^2"},
      "order": "glottis-to-lips",
      "length": 0.17,
      "frames": [
        {"time": 0.0, "areas": [2.6e-4, 2.6e-4, ...]},
        {"time": 0.3, "areas": [...]}
      ]
    }

``length`` is the tract length (m), shared by all frames; each frame has N areas (m², the same N in
every frame) of N equal sections ordered from the glottis to the lips, and a time (s, increasing).
Synthesis moves between frames (raised-cosine weight by default) and holds the last one. Optional keys: "source"
(a free-text description) and, per frame, "s" (the sections' normalised arc lengths).
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field

import numpy as np

from ..errors import InputError
from ..io.atomic import write_bytes_atomic

FORMAT = "warpskin-areas"


@dataclass
class AreaSequence:
    """times (T,) s; areas (T, N) m² glottis → lips; length m; source: description."""

    times: np.ndarray
    areas: np.ndarray
    length: float
    source: str = ""
    extra: dict = field(default_factory=dict)

    def __post_init__(self):
        self.times = np.asarray(self.times, dtype=np.float64).reshape(-1)
        self.areas = np.asarray(self.areas, dtype=np.float64)
        if self.areas.ndim == 1:
            self.areas = self.areas[None]
        check_sequence(self.times, self.areas, self.length, "area sequence")

    @property
    def duration(self) -> float:
        return float(self.times[-1] - self.times[0])


def check_sequence(times, areas, length, where: str):
    if areas.ndim != 2 or areas.shape[1] < 1 or len(areas) < 1:
        raise InputError(f"{where}: expected frames of N areas, got shape {areas.shape}")
    if len(times) != len(areas):
        raise InputError(f"{where}: {len(times)} times for {len(areas)} frames")
    if not (np.isfinite(length) and length > 0):
        raise InputError(f"{where}: length must be > 0 m, got {length!r}")
    if not np.isfinite(times).all() or (len(times) > 1 and np.any(np.diff(times) <= 0)):
        raise InputError(f"{where}: frame times must be finite and increasing")
    bad = ~np.isfinite(areas) | (areas <= 0)
    if bad.any():
        f, i = (int(k) for k in np.argwhere(bad)[0])
        raise InputError(f"{where}: frame {f} section {i} has area {areas[f, i]!r} m² (must be finite and > 0)")


def write_areas(path, seq: AreaSequence):
    """Write an :class:`AreaSequence` as a warpskin area file (atomically)."""
    doc = {
        "format": FORMAT,
        "version": 1,
        "units": {"time": "s", "length": "m", "area": "m^2"},
        "order": "glottis-to-lips",
        "length": float(seq.length),
        "source": seq.source,
        "frames": [{"time": float(t), "areas": [float(a) for a in row]} for t, row in zip(seq.times, seq.areas)],
    }
    doc.update(seq.extra)
    write_bytes_atomic(path, (json.dumps(doc, indent=1) + "\n").encode())


def read_areas(path) -> AreaSequence:
    """Read a warpskin area file; raises :class:`InputError` naming the file and the bad entry."""
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise InputError(f"{path}: no such file")
    try:
        with open(path, encoding="utf-8") as f:
            doc = json.load(f)
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise InputError(f"{path}: not a JSON area file ({exc})") from None
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        raise InputError(f"{path}: not a warpskin area file (missing \"format\": \"{FORMAT}\")")
    if doc.get("version") != 1:
        raise InputError(f"{path}: unsupported area-file version {doc.get('version')!r}")
    units = doc.get("units", {})
    if units.get("area", "m^2") != "m^2" or units.get("length", "m") != "m" or units.get("time", "s") != "s":
        raise InputError(f"{path}: units must be s, m and m^2, got {units}")
    if doc.get("order", "glottis-to-lips") != "glottis-to-lips":
        raise InputError(f"{path}: \"order\" must be \"glottis-to-lips\", got {doc.get('order')!r}")
    frames = doc.get("frames")
    if not isinstance(frames, list) or not frames:
        raise InputError(f"{path}: \"frames\" must be a non-empty list")
    try:
        times = np.array([float(fr.get("time", 0.0)) for fr in frames])
        rows = [np.asarray(fr["areas"], dtype=np.float64) for fr in frames]
        length = float(doc["length"])
    except (KeyError, TypeError, ValueError, AttributeError) as exc:
        raise InputError(f"{path}: malformed frame or length ({exc!r})") from None
    n = {len(r) for r in rows}
    if len(n) != 1:
        raise InputError(f"{path}: frames have different numbers of sections {sorted(n)}")
    areas = np.stack(rows)
    check_sequence(times, areas, length, path)
    return AreaSequence(times, areas, length, str(doc.get("source", "")))
