"""The candy-wrapper scene runs from the runner and writes a USD with both skins."""

from warpskin.runner import run_scene


def test_candy_wrapper_scene_writes_usd_and_reports_areas(wp, tmp_path):
    from pxr import Usd, UsdGeom

    out = tmp_path / "candy.usda"
    s = run_scene("candy-wrapper", out=out, duration=0.5, params={"rings": 17, "segments": 16, "twist_time": 0.4})["scene_summary"]
    assert s["mid_area_ratio_linear"] < 0.02
    assert abs(s["mid_area_ratio_dual_quaternion"] - 1.0) < 0.03
    stage = Usd.Stage.Open(str(out))
    for name in ("linear", "dual_quaternion"):
        mesh = UsdGeom.Mesh(stage.GetPrimAtPath(f"/World/{name}/skin"))
        assert len(mesh.GetPointsAttr().GetTimeSamples()) == 16  # 0.5 s at 30 fps, frame 0 included
