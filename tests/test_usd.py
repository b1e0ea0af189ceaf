"""USD recorder: files written by UsdRecorder, read back with pxr and checked against the inputs.

The references are independent of the writer: the arrays the test handed in, a quaternion-to-matrix
formula written here (for the xform op order and quaternion order), and usd-core's own compliance
checker (``UsdUtils.ComplianceChecker`` where usd-core has it, ``UsdValidation`` from 25.x on).
"""

import math
import os

import numpy as np
import pytest

pxr = pytest.importorskip("pxr")
from pxr import Sdf, Usd, UsdGeom  # noqa: E402

from warpskin.errors import InputError, SimulationError  # noqa: E402
from warpskin.io.memory import InMemoryRecorder  # noqa: E402
from warpskin.io.usd import UsdRecorder, describe_usd, time_code  # noqa: E402

TET_POINTS = np.array([[0.0, 0.0, 0.0], [0.1, 0.0, 0.0], [0.0, 0.1, 0.0], [0.0, 0.0, 0.1]])
TET_FACES = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]], dtype=np.int32)


def open_stage(path):
    """A fresh stage from disk (never a layer cached in this process)."""
    return Usd.Stage.Open(Sdf.Layer.OpenAsAnonymous(str(path)))


def compliance_problems(path) -> list[str]:
    """Errors (and warnings) from usd-core's checker; ComplianceChecker was replaced by UsdValidation."""
    from pxr import UsdUtils

    if hasattr(UsdUtils, "ComplianceChecker"):
        checker = UsdUtils.ComplianceChecker(arkit=False, skipARKitRootLayerCheck=False, rootPackageOnly=False,
                                             skipVariants=False, verbose=False)
        checker.CheckCompliance(str(path))
        return list(checker.GetErrors()) + list(checker.GetFailedChecks()) + list(checker.GetWarnings())
    from pxr import UsdValidation

    validators = UsdValidation.ValidationRegistry().GetOrLoadAllValidators()
    assert len(validators) > 10  # the stage-metadata, geometry and encapsulation checks are there
    errors = UsdValidation.ValidationContext(validators).Validate(Usd.Stage.Open(str(path)))
    return [f"{e.GetName()}: {e.GetMessage()}" for e in errors
            if e.GetType() in (UsdValidation.ValidationErrorType.Error, UsdValidation.ValidationErrorType.Warn)]


def quat_matrix(q):
    """Rotation matrix of a unit quaternion (x, y, z, w) — written out independently of any library."""
    x, y, z, w = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def mesh_path(t):
    """Analytic motion of the tetrahedron (m): a circle in x-y and a drift in z."""
    return TET_POINTS + np.array([0.3 * math.cos(2.0 * t), 0.3 * math.sin(2.0 * t), 0.05 * t])


def body_pose(t):
    axis = np.array([1.0, 2.0, 2.0]) / 3.0
    angle = 1.5 * t
    q = np.r_[axis * math.sin(angle / 2), math.cos(angle / 2)]
    return np.array([0.1 * t, -0.2, 0.3 + t * t]), q


def particles(k):
    n = 3 + k % 4  # the number of particles changes from frame to frame
    rng = np.random.default_rng(k)
    return rng.normal(size=(n, 3)), rng.normal(size=(n, 3)), np.arange(n, dtype=np.int64) + 10 * k


def segments(k):
    m = k % 3
    return np.arange(m * 6, dtype=float).reshape(m, 2, 3) * 0.01 + 0.001 * k


def record_all(rec, fps, n_frames, fail_at=None):
    rec.add_mesh("skin", TET_POINTS, TET_FACES, color=(0.9, 0.6, 0.5))
    rec.add_xform("bodies/jaw", mesh_points=TET_POINTS, mesh_faces=TET_FACES)
    rec.add_points("fluid", radius=0.004, color=(0.2, 0.4, 1.0))
    rec.add_curves("forces", width=0.002)
    for k in range(n_frames):
        if fail_at is not None and k == fail_at:
            raise RuntimeError("simulated failure")
        t = k / fps
        rec.set_mesh_points("skin", mesh_path(t), t)
        rec.set_xform("bodies/jaw", *body_pose(t), t)
        p, v, ids = particles(k)
        rec.set_points("fluid", p, t, velocity=v, id=ids)
        rec.set_curves("forces", segments(k), t)
        rec.set_value("skin", "activation", 0.1 * k, t)
        rec.set_value("", "leaks", k, t)
        rec.set_value("muscles", "excitation", np.linspace(0, 1, 4) * k, t)
        rec.set_value("", "sealed", k % 2 == 0, t)


@pytest.mark.parametrize("ext", [".usda", ".usdc", ".usd"])
def test_file_holds_topology_samples_and_metadata(tmp_path, ext):
    fps, n = 24.0, 7
    out = tmp_path / f"run{ext}"
    with UsdRecorder(out, fps=fps) as rec:
        record_all(rec, fps, n)
    assert sorted(os.listdir(tmp_path)) == [out.name]  # no temporary files left
    with open(out, "rb") as f:
        assert f.read(8).startswith(b"#usda" if ext == ".usda" else b"PXR-USDC")
    stage = open_stage(out)

    # metadata
    assert stage.GetDefaultPrim().GetPath() == Sdf.Path("/World")
    layer = stage.GetRootLayer()
    assert layer.HasTimeCodesPerSecond() and layer.HasFramesPerSecond()
    assert stage.GetTimeCodesPerSecond() == fps and stage.GetFramesPerSecond() == fps
    assert (stage.GetStartTimeCode(), stage.GetEndTimeCode()) == (0, n - 1)
    assert UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.z
    assert stage.HasAuthoredMetadata("metersPerUnit") and UsdGeom.GetStageMetersPerUnit(stage) == 1.0

    # skin mesh: static topology, n samples of points and extent
    mesh = UsdGeom.Mesh(stage.GetPrimAtPath("/World/skin"))
    assert mesh
    for attr in (mesh.GetFaceVertexCountsAttr(), mesh.GetFaceVertexIndicesAttr()):
        assert attr.GetNumTimeSamples() == 0
    assert list(mesh.GetFaceVertexCountsAttr().Get()) == [3] * len(TET_FACES)
    assert list(mesh.GetFaceVertexIndicesAttr().Get()) == TET_FACES.reshape(-1).tolist()
    assert mesh.GetSubdivisionSchemeAttr().Get() == UsdGeom.Tokens.none
    assert mesh.GetPointsAttr().GetTimeSamples() == list(range(n))
    assert mesh.GetExtentAttr().GetTimeSamples() == list(range(n))
    np.testing.assert_allclose(np.array(mesh.GetDisplayColorAttr().Get()), [[0.9, 0.6, 0.5]], rtol=1e-6)
    for k in range(n):
        want = mesh_path(k / fps)
        got = np.array(mesh.GetPointsAttr().Get(k))
        np.testing.assert_allclose(got, want, atol=1e-7)  # float32 storage of values ~0.3 m
        ext = np.array(mesh.GetExtentAttr().Get(k))
        np.testing.assert_allclose(ext, [want.min(0), want.max(0)], atol=1e-7)

    # rigid body: child mesh in local coordinates, world points = R(q) p + x
    body = UsdGeom.Xformable(stage.GetPrimAtPath("/World/bodies/jaw"))
    ops = body.GetOrderedXformOps()
    assert [op.GetOpType() for op in ops] == [UsdGeom.XformOp.TypeTranslate, UsdGeom.XformOp.TypeOrient]
    assert all(op.GetNumTimeSamples() == n for op in ops)
    child = UsdGeom.Mesh(stage.GetPrimAtPath("/World/bodies/jaw/mesh"))
    local = np.array(child.GetPointsAttr().Get())
    np.testing.assert_allclose(local, TET_POINTS, atol=1e-8)
    assert child.GetPointsAttr().GetNumTimeSamples() == 0
    for k in range(n):
        x, q = body_pose(k / fps)
        m = np.array(child.ComputeLocalToWorldTransform(Usd.TimeCode(k)))  # row-vector convention
        world = np.c_[local, np.ones(len(local))] @ m
        np.testing.assert_allclose(world[:, :3], local @ quat_matrix(q).T + x, atol=2e-6)

    # particles: varying counts, widths = diameter, per-point primvars
    pts = UsdGeom.Points(stage.GetPrimAtPath("/World/fluid"))
    assert pts.GetPointsAttr().GetTimeSamples() == list(range(n))
    assert pts.GetWidthsAttr().GetTimeSamples() == list(range(n))
    assert pts.GetWidthsInterpolation() == UsdGeom.Tokens.vertex
    api = UsdGeom.PrimvarsAPI(pts.GetPrim())
    vel, ids = api.GetPrimvar("velocity"), api.GetPrimvar("id")
    assert vel.GetInterpolation() == UsdGeom.Tokens.vertex
    assert str(vel.GetTypeName()) == "float3[]" and str(ids.GetTypeName()) == "int[]"
    for k in range(n):
        p, v, i = particles(k)
        np.testing.assert_allclose(np.array(pts.GetPointsAttr().Get(k)), p, rtol=1e-6, atol=1e-6)
        np.testing.assert_allclose(np.array(pts.GetWidthsAttr().Get(k)), np.full(len(p), 0.008), rtol=1e-6)
        np.testing.assert_allclose(np.array(vel.Get(k)), v, rtol=1e-6, atol=1e-6)
        assert list(ids.Get(k)) == i.tolist()
        ext = np.array(pts.GetExtentAttr().Get(k))
        np.testing.assert_allclose(ext, [p.min(0) - 0.004, p.max(0) + 0.004], atol=1e-6)

    # force arrows: linear curves, two points each, counts follow the segment count
    cv = UsdGeom.BasisCurves(stage.GetPrimAtPath("/World/forces"))
    assert cv.GetTypeAttr().Get() == UsdGeom.Tokens.linear
    assert cv.GetPointsAttr().GetTimeSamples() == list(range(n))
    for k in range(n):
        s = segments(k)
        assert list(cv.GetCurveVertexCountsAttr().Get(k)) == [2] * len(s)
        np.testing.assert_allclose(np.array(cv.GetPointsAttr().Get(k)).reshape(-1, 3), s.reshape(-1, 3), atol=1e-7)

    # custom per-frame values
    root = stage.GetPrimAtPath("/World")
    act = stage.GetPrimAtPath("/World/skin").GetAttribute("warpskin:activation")
    assert act.IsCustom() and str(act.GetTypeName()) == "double"
    assert [act.Get(k) for k in range(n)] == pytest.approx([0.1 * k for k in range(n)], abs=1e-15)
    leaks = root.GetAttribute("warpskin:leaks")
    assert str(leaks.GetTypeName()) == "int64" and [leaks.Get(k) for k in range(n)] == list(range(n))
    assert [root.GetAttribute("warpskin:sealed").Get(k) for k in range(n)] == [k % 2 == 0 for k in range(n)]
    exc = stage.GetPrimAtPath("/World/muscles").GetAttribute("warpskin:excitation")
    np.testing.assert_allclose(np.array(exc.Get(3)), np.linspace(0, 1, 4) * 3)

    assert compliance_problems(out) == []


def test_quaternion_signs_are_kept_continuous(tmp_path):
    out = tmp_path / "q.usda"
    angles = np.linspace(0, 4 * math.pi, 9)  # two full turns: the half-angle form flips sign
    with UsdRecorder(out, fps=8) as rec:
        rec.add_xform("b")
        rec.add_points("empty")
        rec.add_curves("none")
        for k, a in enumerate(angles):
            q = np.array([0, 0, math.sin(a / 2), math.cos(a / 2)])
            rec.set_xform("b", [0, 0, 0], q if k % 2 == 0 else -q, k / 8)
            rec.set_points("empty", np.zeros((0, 3)), k / 8)
            rec.set_curves("none", np.zeros((0, 2, 3)), k / 8)
    stage = open_stage(out)
    op = UsdGeom.Xformable(stage.GetPrimAtPath("/World/b")).GetOrderedXformOps()[1]
    qs = [op.Get(k) for k in range(9)]
    wxyz = np.array([[q.GetReal(), *q.GetImaginary()] for q in qs])
    assert np.all(np.sum(wxyz[1:] * wxyz[:-1], axis=1) > 0)  # neighbours on the same hemisphere
    for k, a in enumerate(angles):  # and still the same rotations
        assert abs(abs(wxyz[k, 0]) - abs(math.cos(a / 2))) < 1e-6 and abs(abs(wxyz[k, 3]) - abs(math.sin(a / 2))) < 1e-6
    assert len(UsdGeom.Points(stage.GetPrimAtPath("/World/empty")).GetPointsAttr().Get(3)) == 0
    assert compliance_problems(out) == []


def test_units_and_up_axis(tmp_path):
    out = tmp_path / "mm.usda"
    with UsdRecorder(out, fps=10, up_axis="Y", meters_per_unit=0.001, root="Model") as rec:
        rec.add_mesh("skin", TET_POINTS, TET_FACES)
        rec.add_xform("body")
        rec.add_points("p", radius=0.002)
        rec.set_mesh_points("skin", TET_POINTS * 2, 0.5)
        rec.set_xform("body", [0.01, 0.02, 0.03], [0, 0, 0, 1], 0.5)
        rec.set_points("p", [[0.001, 0, 0]], 0.5)
    stage = open_stage(out)
    assert UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.y
    assert UsdGeom.GetStageMetersPerUnit(stage) == pytest.approx(0.001)
    assert stage.GetDefaultPrim().GetName() == "Model"
    assert (stage.GetStartTimeCode(), stage.GetEndTimeCode()) == (5, 5)
    skin = UsdGeom.Mesh(stage.GetPrimAtPath("/Model/skin"))
    np.testing.assert_allclose(np.array(skin.GetPointsAttr().Get(5)), TET_POINTS * 2000, rtol=1e-6)  # mm
    op = UsdGeom.Xformable(stage.GetPrimAtPath("/Model/body")).GetOrderedXformOps()[0]
    np.testing.assert_allclose(np.array(op.Get(5)), [10, 20, 30], rtol=1e-12)
    widths = UsdGeom.Points(stage.GetPrimAtPath("/Model/p")).GetWidthsAttr().Get(5)
    assert list(widths) == pytest.approx([4.0])  # diameter 4 mm
    assert compliance_problems(out) == []


def test_time_codes_round_half_up():
    assert time_code(0.1 * 3, 10) == 3  # 3.0000000000000004
    assert time_code(0.7 * 10 / 10, 10) == 7
    assert time_code(0.05, 10) == 1 and time_code(0.15, 10) == 2 and time_code(0.0499, 10) == 0
    assert time_code(1 / 3, 30) == 10


def test_error_mid_run_keeps_frames_so_far(tmp_path):
    out = tmp_path / "fail.usdc"
    rec = UsdRecorder(out, fps=30)
    with pytest.raises(RuntimeError):
        try:
            record_all(rec, 30.0, 10, fail_at=4)
        finally:
            rec.close()
    assert sorted(os.listdir(tmp_path)) == [out.name]
    stage = open_stage(out)
    assert (stage.GetStartTimeCode(), stage.GetEndTimeCode()) == (0, 3)
    mesh = UsdGeom.Mesh(stage.GetPrimAtPath("/World/skin"))
    assert mesh.GetPointsAttr().GetTimeSamples() == [0, 1, 2, 3]
    np.testing.assert_allclose(np.array(mesh.GetPointsAttr().Get(3)), mesh_path(3 / 30), atol=1e-7)
    assert compliance_problems(out) == []
    rec.close()  # a second close does nothing
    with pytest.raises(InputError, match="closed"):
        rec.set_mesh_points("skin", TET_POINTS, 1.0)


def test_flushes_keep_the_last_complete_frame_on_disk(tmp_path):
    out = tmp_path / "live.usda"
    rec = UsdRecorder(out, fps=10, flush_interval=1e-9)  # flush at every new frame
    rec.max_flush_fraction = 1e9  # however long a flush takes on a loaded machine
    rec.add_mesh("skin", TET_POINTS, TET_FACES)
    assert not out.exists()  # nothing before the first complete frame
    for k in range(5):
        rec.set_mesh_points("skin", TET_POINTS + k, k / 10)
        rec.set_value("skin", "k", k, k / 10)
        if k >= 1:  # frame k started: frames 0..k-1 are on disk, complete
            stage = open_stage(out)
            attr = UsdGeom.Mesh(stage.GetPrimAtPath("/World/skin")).GetPointsAttr()
            assert attr.GetTimeSamples() == list(range(k))
            assert stage.GetEndTimeCode() == k - 1
            assert stage.GetPrimAtPath("/World/skin").GetAttribute("warpskin:k").GetTimeSamples() == list(range(k))
    assert rec.flush_count == 4
    rec.abort()  # a hard stop: no final write, the last flush stays
    assert sorted(os.listdir(tmp_path)) == [out.name]
    stage = open_stage(out)
    assert UsdGeom.Mesh(stage.GetPrimAtPath("/World/skin")).GetPointsAttr().GetTimeSamples() == [0, 1, 2, 3]


def test_slow_flushes_are_spaced_out(tmp_path):
    rec = UsdRecorder(tmp_path / "s.usdc", fps=10, flush_interval=1e-9)
    rec.add_mesh("skin", TET_POINTS, TET_FACES)
    rec._export_seconds = 100.0  # as if a flush took 100 s: the next may come only after 1000 s
    for k in range(4):
        rec.set_mesh_points("skin", TET_POINTS, k / 10)
    assert rec.flush_count == 0 and os.listdir(tmp_path) == []
    rec.close()
    assert rec.flush_count == 1 and os.listdir(tmp_path) == ["s.usdc"]


def test_existing_file_is_replaced_only_on_close(tmp_path):
    out = tmp_path / "a.usda"
    out.write_text("old")
    rec = UsdRecorder(out, fps=10, flush_interval=None)
    rec.add_mesh("skin", TET_POINTS, TET_FACES)
    for k in range(3):
        rec.set_mesh_points("skin", TET_POINTS, k / 10)
    assert out.read_text() == "old"
    rec.close()
    stage = open_stage(out)
    assert UsdGeom.Mesh(stage.GetPrimAtPath("/World/skin")).GetPointsAttr().GetNumTimeSamples() == 3
    # the same path again in the same process (the USD layer registry must not get in the way)
    with UsdRecorder(out, fps=10) as rec:
        rec.add_mesh("other", TET_POINTS, TET_FACES)
    stage = open_stage(out)
    assert stage.GetPrimAtPath("/World/other") and not stage.GetPrimAtPath("/World/skin")


def test_unwritable_outputs_are_input_errors(tmp_path):
    with pytest.raises(InputError, match="does not exist"):
        UsdRecorder(tmp_path / "missing" / "x.usd", fps=30)
    (tmp_path / "dir.usd").mkdir()
    with pytest.raises(InputError, match="it is a folder"):
        UsdRecorder(tmp_path / "dir.usd", fps=30)
    with pytest.raises(InputError, match=r"\.usda"):
        UsdRecorder(tmp_path / "x.obj", fps=30)
    (tmp_path / "file").write_text("")
    with pytest.raises(InputError):
        UsdRecorder(tmp_path / "file" / "x.usd", fps=30)
    if os.path.isdir("/proc/self"):  # a folder nobody (not even root) can create files in
        with pytest.raises(InputError, match="cannot write"):
            UsdRecorder("/proc/self/x.usda", fps=30)
    if os.geteuid() != 0:
        ro = tmp_path / "ro"
        ro.mkdir()
        ro.chmod(0o500)
        try:
            with pytest.raises(InputError, match="cannot write"):
                UsdRecorder(ro / "x.usd", fps=30)
        finally:
            ro.chmod(0o700)
    for bad in (dict(fps=0), dict(fps=float("nan")), dict(fps=30, up_axis="X"), dict(fps=30, meters_per_unit=-1),
                dict(fps=30, root="a/b"), dict(fps=30, root="1x")):
        with pytest.raises(InputError):
            UsdRecorder(tmp_path / "y.usd", **bad)
    assert sorted(os.listdir(tmp_path)) == ["dir.usd", "file"]


@pytest.mark.parametrize("make", [lambda p: UsdRecorder(p / "e.usda", fps=10), lambda p: InMemoryRecorder()])
def test_bad_input_is_rejected_naming_the_path(tmp_path, make):
    rec = make(tmp_path)
    rec.add_mesh("skin", TET_POINTS, TET_FACES)
    rec.add_xform("body")
    rec.add_points("pts")
    with pytest.raises(InputError, match="skin"):
        rec.add_mesh("skin", TET_POINTS, TET_FACES)
    with pytest.raises(InputError, match="face 1"):
        rec.add_mesh("bad", TET_POINTS, [[0, 1, 2], [0, 1, 4]])
    with pytest.raises(InputError, match=r"\(m, 3\)"):
        rec.add_mesh("bad", TET_POINTS, [[0, 1, 2, 3]])
    with pytest.raises(InputError, match="not a valid prim name"):
        rec.add_points("bad name")
    with pytest.raises(InputError, match="expected 4"):
        rec.set_mesh_points("skin", TET_POINTS[:3], 0.0)
    with pytest.raises(SimulationError, match=r"skin: points 2 is not finite at t=0.1"):
        rec.set_mesh_points("skin", np.where(np.arange(4)[:, None] == 2, np.nan, TET_POINTS), 0.1)
    with pytest.raises(InputError, match="no mesh 'skins'|no mesh"):
        rec.set_mesh_points("skins", TET_POINTS, 0.0)
    with pytest.raises(InputError, match="unit length"):
        rec.set_xform("body", [0, 0, 0], [0, 0, 0, 2], 0.0)
    with pytest.raises(SimulationError):
        rec.set_xform("body", [0, np.inf, 0], [0, 0, 0, 1], 0.0)
    with pytest.raises(InputError, match="per-point value"):
        rec.set_points("pts", np.zeros((3, 3)), 0.0, v=np.zeros(4))
    with pytest.raises(InputError, match="color"):
        rec.add_points("c", color=(2, 0, 0))
    with pytest.raises(InputError):
        rec.set_value("skin", "bad name", 1.0, 0.0)
    with pytest.raises(InputError):
        rec.set_value("skin", "v", "text", 0.0)
    if isinstance(rec, UsdRecorder):  # a prim inside a moving frame would be moved twice
        with pytest.raises(InputError, match="moving frame"):
            rec.add_mesh("body/extra", TET_POINTS, TET_FACES)
        with pytest.raises(InputError, match="inside mesh"):
            rec.add_points("skin/p")
    rec.close()


def test_point_value_type_changes(tmp_path):
    rec = UsdRecorder(tmp_path / "pv.usda", fps=10)
    rec.add_points("p")
    rec.set_points("p", np.zeros((2, 3)), 0.0, a=np.array([1, 2]), b=np.zeros((2, 3)))
    with pytest.raises(InputError, match="'a' changed type"):
        rec.set_points("p", np.ones((2, 3)), 0.1, a=np.array([1.5, 2.0]))
    with pytest.raises(InputError, match="'b' changed type or width"):
        rec.set_points("p", np.ones((2, 3)), 0.1, b=np.zeros((2, 2)))
    rec.set_points("p", np.ones((2, 3)), 0.2, a=np.array([3, 4]), b=np.ones((2, 3), dtype=np.int32))
    rec.close()
    stage = open_stage(tmp_path / "pv.usda")
    pts = UsdGeom.Points(stage.GetPrimAtPath("/World/p"))
    assert pts.GetPointsAttr().GetTimeSamples() == [0, 2]  # the rejected frame left nothing behind
    b = UsdGeom.PrimvarsAPI(pts.GetPrim()).GetPrimvar("b")
    assert str(b.GetTypeName()) == "float3[]" and np.array(b.Get(2)).tolist() == [[1, 1, 1], [1, 1, 1]]


def test_value_type_changes(tmp_path):
    rec = UsdRecorder(tmp_path / "v.usda", fps=10)
    rec.set_value("", "a", 1, 0.0)
    with pytest.raises(InputError, match="was int64, now double"):
        rec.set_value("", "a", 2.5, 0.1)
    rec.set_value("", "b", 1.5, 0.0)
    rec.set_value("", "b", 2, 0.1)
    rec.close()
    stage = open_stage(tmp_path / "v.usda")
    b = stage.GetPrimAtPath("/World").GetAttribute("warpskin:b")
    assert [b.Get(0), b.Get(1)] == [1.5, 2.0]


def test_in_memory_recorder_matches_the_usd_file(tmp_path):
    fps, n = 20.0, 5
    mem = InMemoryRecorder()
    record_all(mem, fps, n)
    mem.close()
    out = tmp_path / "m.usdc"
    with UsdRecorder(out, fps=fps) as rec:
        record_all(rec, fps, n)
    stage = open_stage(out)
    times = [k / fps for k in range(n)]
    assert mem.closed and mem.close_count == 1
    assert mem.times("skin") == times and mem.times() == times
    np.testing.assert_array_equal(mem.meshes["skin"]["faces"], TET_FACES)
    skin = UsdGeom.Mesh(stage.GetPrimAtPath("/World/skin")).GetPointsAttr()
    body = UsdGeom.Xformable(stage.GetPrimAtPath("/World/bodies/jaw")).GetOrderedXformOps()
    fluid = UsdGeom.Points(stage.GetPrimAtPath("/World/fluid"))
    vel = UsdGeom.PrimvarsAPI(fluid.GetPrim()).GetPrimvar("velocity")
    for k, t in enumerate(times):
        np.testing.assert_allclose(mem.meshes["skin"]["frames"][t], np.array(skin.Get(k)), atol=1e-7)
        x, q = mem.xforms["bodies/jaw"]["frames"][t]
        np.testing.assert_allclose(np.array(body[0].Get(k)), x, atol=1e-12)
        quat = body[1].Get(k)
        np.testing.assert_allclose([*quat.GetImaginary(), quat.GetReal()], q, atol=1e-7)
        np.testing.assert_allclose(mem.points["fluid"]["frames"][t]["velocity"], np.array(vel.Get(k)), atol=1e-6)
        np.testing.assert_allclose(mem.curves["forces"]["frames"][t], segments(k))
        assert mem.values[("", "leaks")][t] == k
    np.testing.assert_allclose(mem.values[("muscles", "excitation")][times[2]], np.linspace(0, 1, 4) * 2)


def test_describe_usd(tmp_path):
    out = tmp_path / "d.usda"
    with UsdRecorder(out, fps=25) as rec:
        record_all(rec, 25.0, 4)
    info = describe_usd(out)
    assert info["default_prim"] == "/World" and info["fps"] == 25 and info["time_codes_per_second"] == 25
    assert (info["start"], info["end"]) == (0, 3) and info["up_axis"] == "Z" and info["format"] == "usda"
    prims = {p["path"]: p for p in info["prims"]}
    assert prims["/World/skin"] == {"path": "/World/skin", "type": "Mesh", "points": 4, "faces": 4, "samples": 4}
    assert prims["/World/bodies/jaw"]["samples"] == 4 and prims["/World/bodies/jaw/mesh"]["samples"] == 0
    assert prims["/World/fluid"]["points"] == 6 and sorted(prims["/World/fluid"]["primvars"]) == ["id", "velocity"]
    assert prims["/World/forces"]["segments"] == 2
    custom = {(c["path"], c["name"]): c for c in info["custom"]}
    assert custom[("/World/skin", "warpskin:activation")]["samples"] == 4
    assert custom[("/World", "warpskin:leaks")]["type"] == "int64"
    foreign = tmp_path / "foreign.usda"  # a file from elsewhere, without any of our metadata
    stage = Usd.Stage.CreateNew(str(foreign))
    UsdGeom.Sphere.Define(stage, "/a/b")
    stage.GetRootLayer().Save()
    del stage
    info = describe_usd(foreign)
    assert info["default_prim"] is None and info["fps"] is None and info["start"] is None and info["up_axis"] is None
    assert [(p["path"], p["type"], p["samples"]) for p in info["prims"]] == [("/a", "-", 0), ("/a/b", "Sphere", 0)]
    (tmp_path / "junk.usda").write_text("#usda 1.0\n(garbage")
    with pytest.raises(InputError, match="junk.usda"):
        describe_usd(tmp_path / "junk.usda")
    with pytest.raises(InputError, match="no such file"):
        describe_usd(tmp_path / "none.usd")


def test_compliance_checker_sees_missing_metadata(tmp_path):
    """Negative control: the checker used above does report a stage without the metadata we author."""
    bare = tmp_path / "bare.usda"
    stage = Usd.Stage.CreateNew(str(bare))
    UsdGeom.Xform.Define(stage, "/World")
    stage.GetRootLayer().Save()
    del stage
    problems = " ".join(compliance_problems(bare)).lower()
    assert "default" in problems and ("upaxis" in problems or "up axis" in problems)
