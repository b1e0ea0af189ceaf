"""Speech from a running simulation: the skinned airway's area function drives the synthesizer.

Each render frame, :meth:`SkinVoice.step` cuts the current skin with the centreline planes
(:class:`.areas.AreaFunctionTracker`), hands the areas (glottis → lips) to the tube as the target
for the next ``frame_dt`` seconds of audio (:class:`.synth.TubeSynth`, areas interpolated across
the frame) and returns those audio samples — the paper's speech demo (§4.2), without the OSC hop
ArtiSynth used.
"""

from __future__ import annotations

from dataclasses import fields

import numpy as np

from ..errors import InputError
from .areas import AreaFunctionTracker
from .glottis import TwoMassParams
from .subglottal import SubglottalParams
from .synth import BufferOutput, TubeSynth
from .tube import TubeParams


class SkinVoice:
    """faces (m, 3) and n_points of the skin; centreline (K, 3) m; ``lips_first``: the centreline runs
    lips → glottis (ArtiSynth's does). ``glottis``, ``subglottal``, ``params`` as in :class:`TubeSynth`
    (``self.synth``; change the glottis while running with ``self.synth.set_glottis``, e.g. a Q from
    :func:`.pitch.q_for_f0` on the current areas). Other options go to :class:`AreaFunctionTracker`
    (``area_options``).

    ``interpolation`` of the areas between frames: 'linear' (the tube moves linearly to each new frame's
    areas over that frame: dA/dt jumps at every frame, and the moving-wall term turns a jump into a click
    where the tract moves fast) or 'smooth': the quadratic B-spline through the frames (from the midpoint
    of frames k−2, k−1 to that of k−1, k, with frame k−1 as control point), whose dA/dt is continuous; it
    needs no frame ahead but lags the skin by 1.5 frames (15 ms at 100 fps). Each frame then runs in
    sub-buffers of equal length (≥ 32 samples, at most 16), linear in between."""

    def __init__(
        self,
        faces,
        n_points: int,
        centreline,
        *,
        n_planes: int = 20,
        lips_first: bool = False,
        fs: float = 44100.0,
        n_cells: int | None = None,
        params: TubeParams = TubeParams(),
        glottis: TwoMassParams = TwoMassParams(),
        subglottal: SubglottalParams | None = SubglottalParams(),
        min_area: float = 1e-6,
        area_options: dict | None = None,
        interpolation: str = "linear",
        device=None,
    ):
        if interpolation not in ("linear", "smooth"):
            raise InputError(f"interpolation must be 'linear' or 'smooth', got {interpolation!r}")
        self.interpolation = interpolation
        self._knots = None  # (midpoint of the last two frames, the last frame) for 'smooth'
        self.tracker = AreaFunctionTracker(faces, n_points, centreline, n_planes, device=device, **(area_options or {}))
        self.lips_first = bool(lips_first)
        self.min_area = float(min_area)
        self.fs = float(fs)
        self.synth = TubeSynth(
            n_cells, self.tracker.planes.length, fs=fs, params=params, glottis=glottis, subglottal=subglottal,
            device=device,
        )
        self.area_function = None
        #: the last buffer's :class:`.synth.BufferOutput` (lip and glottal flow, pressure, subglottal pressure)
        self.last = None
        self._started = False

    def areas(self, points) -> np.ndarray:
        """The tract areas (N,) m², glottis → lips, of the skin at ``points``, floored at ``min_area``."""
        self.area_function = self.tracker.update(points)
        a = self.area_function.areas
        return np.maximum(a[::-1] if self.lips_first else a, self.min_area)

    def step(self, points, frame_dt: float) -> np.ndarray:
        """Radiated pressure (Pa) for the next ``frame_dt`` s, the tract moving to the shape of ``points``
        (the glottal flow of the same samples: ``self.last.glottal_flow[0]``, m³/s)."""
        n = int(round(frame_dt * self.fs))
        if n < 1:
            raise InputError(f"frame_dt must be at least one sample (1/{self.fs:g} s), got {frame_dt}")
        target = self.areas(points)
        if not self._started:  # start from the first shape instead of the synthesizer's default tube
            self.synth.set_areas(target, now=True)
            self._knots = (target, target)
            self._started = True
        if self.interpolation == "linear":
            self.last = self.synth.run(n, target)
            return self.last.pressure[0]
        m0, c = self._knots
        m1 = 0.5 * (c + target)
        parts = _equal_parts(n)
        outs = []
        for j in range(1, parts + 1):
            u = j / parts
            outs.append(self.synth.run(n // parts, (1 - u) ** 2 * m0 + 2 * u * (1 - u) * c + u * u * m1))
        self._knots = (m1, target)
        self.last = BufferOutput(*(np.concatenate([getattr(o, f.name) for o in outs], axis=1) for f in fields(BufferOutput)))
        return self.last.pressure[0]


def _equal_parts(n: int, shortest: int = 32, most: int = 16) -> int:
    """The largest number of equal sub-buffers (≤ ``most``, each ≥ ``shortest`` samples) that divide ``n``."""
    for k in range(min(most, n // shortest), 1, -1):
        if n % k == 0:
            return k
    return 1
