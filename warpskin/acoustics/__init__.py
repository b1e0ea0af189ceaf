"""Airway acoustics: area functions from meshes and a source-filter speech synthesizer.

Modules: :mod:`.areas` (plane sections of a skin → area function), :mod:`.tube` (tube parameters,
chain-matrix transfer function), :mod:`.synth` (time-domain tube + two-mass glottis),
:mod:`.glottis`, :mod:`.subglottal` (trachea and bronchi below the glottis), :mod:`.pitch` (F0
control), :mod:`.formants` (peak picking, LPC, closed-phase LPC), :mod:`.voice` (a deforming skin drives the
synthesizer), :mod:`.areafile` (JSON area files), :mod:`.wav`, :mod:`.vowels` (Fant's data and
reference formants), :mod:`.plots` (optional matplotlib), :mod:`.cli` (``warpskin speech``).
Warp is imported only when a sectioner or synthesizer is built.
"""

from .areafile import AreaSequence, read_areas, write_areas
from .areas import AreaFunction, AreaFunctionTracker, area_function, centreline_planes, read_centreline
from .formants import closed_phase_formants, closed_phase_tracks, formant_tracks, lpc_formants, tract_formants
from .glottis import TwoMassParams
from .pitch import q_for_f0
from .subglottal import SubglottalParams
from .synth import TubeSynth, synthesize
from .tube import TubeParams, transfer_function
from .voice import SkinVoice
from .vowels import fant_vowel
from .wav import read_wav, write_wav

__all__ = [
    "AreaFunction",
    "AreaFunctionTracker",
    "AreaSequence",
    "SkinVoice",
    "SubglottalParams",
    "TubeParams",
    "TubeSynth",
    "TwoMassParams",
    "area_function",
    "centreline_planes",
    "closed_phase_formants",
    "closed_phase_tracks",
    "fant_vowel",
    "formant_tracks",
    "lpc_formants",
    "q_for_f0",
    "read_areas",
    "read_centreline",
    "read_wav",
    "synthesize",
    "tract_formants",
    "transfer_function",
    "write_areas",
    "write_wav",
]
