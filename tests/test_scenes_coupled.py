"""The figure2 and skin-contact scenes run from the runner and write what they promise."""

import pytest

from warpskin import InputError
from warpskin.runner import run_scene


def test_figure2_push_on_skin_moves_both_masters(wp, tmp_path):
    from pxr import Usd, UsdGeom

    out = tmp_path / "fig2.usda"
    s = run_scene("figure2", out=out, duration=0.2)["scene_summary"]
    assert s["skin: bone angle (deg)"] > 0.05 and s["skin: max FEM displacement (mm)"] > 0.1
    assert s["body: bone angle (deg)"] > 0.05 and s["fem: max FEM displacement (mm)"] > 0.1
    stage = Usd.Stage.Open(str(out))
    curves = UsdGeom.BasisCurves(stage.GetPrimAtPath("/World/forces"))
    assert len(curves.GetPointsAttr().Get(3)) == 6  # three arrows, two points each
    for t in ("body", "fem", "skin"):
        assert stage.GetPrimAtPath(f"/World/{t}/skin").IsValid()
    with pytest.raises(InputError):
        run_scene("figure2", duration=0.01, params={"force": -1.0})


def test_skin_contact_box_comes_to_rest_on_the_skin(wp, tmp_path):
    s = run_scene("skin-contact", out=tmp_path / "c.usdc", duration=0.6)["scene_summary"]
    assert s["contacts"] > 0 and s["min gap (mm)"] > -1.0
    assert abs(s["contact force z (N)"] - s["box weight (N)"]) < 0.02 * s["box weight (N)"]
