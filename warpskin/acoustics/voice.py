"""Speech from a running simulation: the skinned airway's area function drives the synthesizer.

Each render frame, :meth:`SkinVoice.step` cuts the current skin with the centreline planes
(:class:`.areas.AreaFunctionTracker`), hands the areas (glottis → lips) to the tube as the target
for the next ``frame_dt`` seconds of audio (:class:`.synth.TubeSynth`, areas interpolated across
the frame) and returns those audio samples — the paper's speech demo (§4.2), without the OSC hop
ArtiSynth used.
"""

from __future__ import annotations

import numpy as np

from ..errors import InputError
from .areas import AreaFunctionTracker
from .glottis import TwoMassParams
from .subglottal import SubglottalParams
from .synth import TubeSynth
from .tube import TubeParams


class SkinVoice:
    """faces (m, 3) and n_points of the skin; centreline (K, 3) m; ``lips_first``: the centreline runs
    lips → glottis (ArtiSynth's does). ``glottis``, ``subglottal``, ``params`` as in :class:`TubeSynth`
    (``self.synth``; change the glottis while running with ``self.synth.set_glottis``, e.g. a Q from
    :func:`.pitch.q_for_f0` on the current areas). Other options go to :class:`AreaFunctionTracker`
    (``area_options``)."""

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
        device=None,
    ):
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
            self._started = True
        self.last = self.synth.run(n, target)
        return self.last.pressure[0]
