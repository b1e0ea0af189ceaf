"""Warp initialisation and device selection shared by the API, the CLI and the benchmarks."""

from __future__ import annotations

import os

from .errors import InputError

_initialised = False


def init_warp(quiet: bool = True):
    """Import and initialise Warp once; return the ``warp`` module.

    ``WARP_CACHE_PATH`` (if set) chooses the kernel cache folder, as Warp documents.
    """
    global _initialised
    import warp as wp

    if not _initialised:
        if quiet:
            # warp >= 1.17 has log levels; older versions a quiet flag
            if hasattr(wp, "LOG_WARNING"):
                wp.config.log_level = wp.LOG_WARNING
            else:
                wp.config.quiet = True
        cache = os.environ.get("WARP_CACHE_PATH")
        if cache:
            wp.config.kernel_cache_dir = cache
        wp.init()
        _initialised = True
    return wp


def resolve_device(device=None):
    """Return a Warp device for ``device`` (``None``, ``"cpu"``, ``"cuda"``, ``"cuda:0"`` or a device).

    Raises :class:`InputError` if the device does not exist on this machine.
    """
    wp = init_warp()
    if device is None:
        return wp.get_device("cpu")
    if not isinstance(device, str):
        return device
    try:
        return wp.get_device(device)
    except Exception as exc:  # Warp raises RuntimeError/ValueError for unknown devices
        names = [str(d) for d in wp.get_devices()]
        raise InputError(f"device {device!r} is not available here (available: {', '.join(names)})") from exc
