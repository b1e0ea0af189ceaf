"""Scenes: ready-made simulations that the command-line runner drives.

A scene module in :mod:`warpskin.scenes` defines ``SCENE``, a subclass of :class:`Scene`. The runner
(:mod:`warpskin.runner`) builds it with parameters from ``--set key=value``, calls :meth:`Scene.setup`
once with a :class:`~warpskin.recorder.Recorder`, then alternates :meth:`Scene.step` and, once per
output frame, :meth:`Scene.record`. Times in seconds, lengths in metres.
"""

from __future__ import annotations

import abc

from .errors import InputError


class Scene(abc.ABC):
    #: one-line description shown by ``warpskin list``
    description: str = ""
    #: parameters and their defaults; ``--set key=value`` values are converted to the default's type
    params: dict = {}
    #: default simulated time (s), time step (s) and output frame rate (1/s)
    duration: float = 1.0
    dt: float = 1.0e-2
    fps: float = 30.0

    def __init__(self, device="cpu", **params):
        unknown = sorted(set(params) - set(self.params))
        if unknown:
            known = ", ".join(sorted(self.params)) or "none"
            raise InputError(f"scene {type(self).__name__}: unknown parameter(s) {', '.join(unknown)} (known: {known})")
        self.device = device
        self.p = {**self.params, **params}
        self.time = 0.0

    @classmethod
    def convert_param(cls, key: str, text: str):
        """Convert the text of ``--set key=text`` to the type of the parameter's default."""
        if key not in cls.params:
            known = ", ".join(sorted(cls.params)) or "none"
            raise InputError(f"unknown parameter {key!r} (known: {known})")
        default = cls.params[key]
        try:
            if isinstance(default, bool):
                if text.lower() in ("1", "true", "yes", "on"):
                    return True
                if text.lower() in ("0", "false", "no", "off"):
                    return False
                raise ValueError(text)
            return type(default)(text)
        except ValueError:
            raise InputError(f"parameter {key}: {text!r} is not a valid {type(default).__name__}") from None

    def setup(self, recorder):
        """Author static topology (meshes, xforms, point sets) on ``recorder``."""

    @abc.abstractmethod
    def step(self, dt: float):
        """Advance the simulation by ``dt`` seconds (the scene may sub-step)."""

    def record(self, recorder, time: float):
        """Author this frame's samples on ``recorder``."""

    def summary(self) -> dict:
        """Numbers to print at the end of a run (e.g. final areas, leak count)."""
        return {}
