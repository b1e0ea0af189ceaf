"""Ready scenes that ``warpskin run NAME`` runs (installed as ``warpskin.scenes``).

Each scene is a module here that defines a subclass of :class:`warpskin.scene.Scene` named ``SCENE``.
The module name with ``_`` replaced by ``-`` is the scene's CLI name (``dam_break`` → ``dam-break``).
"""
