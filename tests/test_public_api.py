"""The public API: every exported name resolves, and importing warpskin stays light."""

import subprocess
import sys

import warpskin


def test_every_public_name_resolves():
    for name in warpskin.__all__:
        assert getattr(warpskin, name) is not None, name


def test_import_does_not_load_warp_or_usd():
    code = "import sys, warpskin; print('warp' in sys.modules, 'pxr' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()
    assert out == ["False", "False"]
