"""Warp kernels of warpskin, one module per physics area (installed as ``warpskin.kernels``).

Kernels are pure functions of arrays; the Python layer in :mod:`warpskin` orders their launches.
Modules: ``skinning`` (forward map, G, Gᵀ), ``rigid``, ``fem``, ``sph``, ``acoustics`` and others as
they are added. Each Python file is one Warp module, compiled once and cached.
"""
