"""The ArtiSynth tongue loader against the counts and values the airway data README documents."""

import numpy as np
import pytest

from warpskin.errors import InputError
from warpskin.io.apdl import read_create_muscles, read_fibers
from warpskin.io.artisynth import load_tongue, read_exciter_file

# README 4.6 table: (name, elements, fascicles, segments)
BUNDLES = [
    ("GGP_L", 49, 12, 128), ("GGP_R", 49, 12, 128), ("GGM_L", 11, 4, 36), ("GGM_R", 11, 4, 36),
    ("GGA_L", 14, 6, 44), ("GGA_R", 14, 6, 44), ("STY_L", 16, 9, 65), ("STY_R", 16, 9, 65),
    ("GH_L", 12, 6, 36), ("GH_R", 12, 6, 36), ("MH_L", 24, 14, 56), ("MH_R", 24, 14, 56),
    ("HG_L", 20, 10, 50), ("HG_R", 20, 10, 50), ("VERT_L", 94, 27, 90), ("VERT_R", 94, 27, 90),
    ("TRANS_L", 132, 51, 127), ("TRANS_R", 132, 51, 127), ("IL_L", 14, 4, 56), ("IL_R", 14, 4, 56),
    ("SL", 102, 22, 198),
]
MAX_FORCE = {"GGA": 18, "GGM": 12, "GGP": 37, "STY": 24, "HG": 65, "VERT": 20, "TRANS": 50, "IL": 9, "SL": 19,
             "GH": 17.5, "MH": 39}


@pytest.fixture(scope="module")
def tongue(airway_data):
    return load_tongue(airway_data)


def test_nodes_and_rest_geometry(tongue):
    assert tongue.n_nodes == 948 and tongue.n_mesh_nodes == 946
    assert tongue.styloid_nodes.tolist() == [946, 947]
    np.testing.assert_allclose(tongue.rest_points[946:] * 1e3, [[151.84029, 35.891287, 125.0],
                                                              [151.84029, -35.891287, 125.0]], atol=1e-9)
    lo, hi = tongue.rest_points[:946].min(0) * 1e3, tongue.rest_points[:946].max(0) * 1e3
    np.testing.assert_allclose(lo, [60.64, -32.53, 54.68], atol=0.01)
    np.testing.assert_allclose(hi, [133.09, 32.53, 114.16], atol=0.01)
    # rest file vs node file (+2 mm in x): 0.76 mm mean, 2.57 mm max (README 4.3)
    d = np.linalg.norm(tongue.rest_points - (tongue.node_file_points + [0.002, 0, 0]), axis=1) * 1e3
    assert d.mean() == pytest.approx(0.76, abs=0.005) and d.max() == pytest.approx(2.57, abs=0.005)


def test_hexes_positive_and_rest_volume(tongue):
    assert tongue.hexes.shape == (740, 8) and tongue.element_ids.tolist() == list(range(1, 741))
    assert tongue.hexes.min() == 0 and tongue.hexes.max() == 945
    v = tongue.hex_volumes()
    assert (v > 0).all()
    assert (tongue.hex_volumes(tongue.node_file_points) > 0).all()
    assert v.sum() * 1e9 == pytest.approx(102298, abs=1)  # mm³
    # independent check: the trilinear hex volume by 2x2x2 Gauss quadrature of det J, written out
    # here, equals the loader's "trilinear" method and is close to the 6-tet total
    g = np.array([-1, 1]) / np.sqrt(3)
    sgn = np.array([[-1, -1, -1], [1, -1, -1], [1, 1, -1], [-1, 1, -1], [-1, -1, 1], [1, -1, 1], [1, 1, 1], [-1, 1, 1]])
    X = tongue.rest_points[tongue.hexes]  # (740, 8, 3)
    vg = np.zeros(len(X))
    for a in g:
        for b in g:
            for c in g:
                xi = np.array([a, b, c])
                dN = np.empty((8, 3))
                for k in range(8):
                    f = 1 + sgn[k] * xi
                    dN[k] = sgn[k] * np.array([f[1] * f[2], f[0] * f[2], f[0] * f[1]]) / 8
                vg += np.linalg.det(np.einsum("eki,kj->eij", X, dN))
    assert (vg > 0).all()
    np.testing.assert_allclose(tongue.hex_volumes(method="trilinear"), vg, rtol=1e-12)
    assert vg.sum() == pytest.approx(v.sum(), rel=1e-4)
    # symmetry: elements 371-740 mirror 1-370 about y = 0
    c = tongue.rest_points[tongue.hexes].mean(1)
    assert (c[:370, 1] < 0).all() and (c[370:, 1] > 0).all()


def test_bundles_table(tongue):
    assert [(b.name, len(b.elements), len(b.fascicles), len(b.segments)) for b in tongue.bundles] == BUNDLES
    assert sum(len(b.fascicles) for b in tongue.bundles) == 308
    assert sum(len(b.segments) for b in tongue.bundles) == 1574
    allel = np.concatenate([b.elements for b in tongue.bundles])
    assert len(allel) == 874 and len(np.unique(allel)) == 564
    assert (np.bincount(allel, minlength=740) > 1).sum() == 270
    for b in tongue.bundles:
        assert len(np.unique(b.elements)) == len(b.elements)
        seg = b.segments
        # segments are the consecutive node pairs of the fascicles, in order
        ref = np.concatenate([np.c_[f[:-1], f[1:]] for f in b.fascicles])
        assert np.array_equal(seg, ref) and len(b.segment_fascicle) == len(seg)
        m = b.muscle
        assert b.max_force == pytest.approx(MAX_FORCE[m] / (1 if m == "SL" else 2))
    # _R lists are the _L lists + 370 (README 4.2)
    for i in range(0, 20, 2):
        assert np.array_equal(tongue.bundles[i + 1].elements, tongue.bundles[i].elements + 370)
    # first GGP_L descriptors in expansion order: ids 18 20 22 28 ... (CreateMuscles.mac line 47 on)
    assert tongue.bundles[0].elements[:4].tolist() == [17, 19, 21, 27]
    # STY fascicles end on the styloid node of their side
    sty_l, sty_r = tongue.bundles[6], tongue.bundles[7]
    assert {int(f[-1]) for f in sty_l.fascicles} == {947} and {int(f[-1]) for f in sty_r.fascicles} == {946}
    assert tongue.rest_points[947, 1] < 0
    # bundles sides: _L at y < 0
    for b in tongue.bundles[:20]:
        y = tongue.rest_points[tongue.hexes[b.elements]].mean((0, 1))[1]
        assert (y < 0) == b.name.endswith("_L")


def test_exciters(tongue):
    names = [e.name for e in tongue.exciters]
    assert names[:11] == ["GGP", "GGM", "GGA", "STY", "GH", "MH", "HG", "VERT", "TRANS", "IL", "SL"]
    assert len(names) == 26
    assert [t.bundle for t in tongue.exciter("GGP").targets] == [0, 1]
    assert [t.bundle for t in tongue.exciter("SL").targets] == [20]
    sl_l = tongue.exciter("SL_L")
    assert {t.kind for t in sl_l.targets} == {"fibre"} and sorted(t.index for t in sl_l.targets) == list(range(108))
    sl_r = tongue.exciter("SL_R")
    assert sorted(t.index for t in sl_r.targets) == list(range(90, 198))
    tr = tongue.exciter("TRANSa")
    assert sorted({t.bundle for t in tr.targets}) == [16, 17]
    assert sorted(t.index for t in tr.targets if t.bundle == 16) == list(range(84, 132))
    ggpp = tongue.exciter("GGPp")
    assert sum(t.bundle == 0 for t in ggpp.targets) == 41
    assert len(tongue.exciter("GGMa").targets) == 20


def test_attachments(tongue):
    assert len(tongue.jaw_nodes) == 59 and len(tongue.hyoid_nodes) == 56
    assert tongue.jaw_nodes[:3].tolist() == [362, 363, 364] and tongue.hyoid_nodes[-1] == 583
    assert len(tongue.attached_nodes) == 117
    assert tongue.material.c10 == 1037 and tongue.material.kappa == pytest.approx(10 * 1037)
    # jaw nodes move rigidly between the node file (+2 mm) and the rest file: 1.6314° about +y
    P = tongue.node_file_points[tongue.jaw_nodes] + [0.002, 0, 0]
    Q = tongue.rest_points[tongue.jaw_nodes]
    Pc, Qc = P - P.mean(0), Q - Q.mean(0)
    U, _, Vt = np.linalg.svd(Pc.T @ Qc)
    R = (U @ Vt).T
    assert np.degrees(np.arccos((np.trace(R) - 1) / 2)) == pytest.approx(1.6314, abs=1e-3)
    assert np.abs(Pc @ R.T - Qc).max() < 1e-6


def test_macro_and_exciter_errors(tmp_path):
    p = tmp_path / "c.mac"
    p.write_text("nb_muscles = 1\nmuscleName(1) = 'A'\nESEL,S,ELEM,,1,9,4\nESEL,A,ELEM,,2\nCM,A,ELEM\n")
    assert read_create_muscles(p) == [("A", [1, 5, 9, 2], 5)]
    p.write_text("nb_muscles = 1\nESEL,S,ELEM,,5,2\nCM,A,ELEM\n")
    with pytest.raises(InputError, match=r"c.mac:2: bad element range"):
        read_create_muscles(p)
    p.write_text("nb_muscles = 1\nESEL,R,ELEM,,5\nCM,A,ELEM\n")
    with pytest.raises(InputError, match=r"c.mac:2: unsupported selection"):
        read_create_muscles(p)
    p.write_text("nb_muscles = 1\nmuscleName(1) = 'B'\nESEL,S,ELEM,,1\nCM,A,ELEM\n")
    with pytest.raises(InputError, match="muscleName"):
        read_create_muscles(p)
    f = tmp_path / "f.mac"
    f.write_text("FIBER(1,1,1)=5\nFIBER(2,1,1)=6\t! comment\nNB_NODES_FIBER(1,1)=2\nNB_FIBERS(1)=1\n")
    assert read_fibers(f) == [[[5, 6]]]
    f.write_text("FIBER(1,1,1)=5\nNB_NODES_FIBER(1,1)=2\nNB_FIBERS(1)=1\n")
    with pytest.raises(InputError, match=r"FIBER\(2,1,1\) is missing"):
        read_fibers(f)
    f.write_text("FIBER(1,1,1)=5\nFIBER(2,1,1)=6\nFIBER(3,1,1)=7\nNB_NODES_FIBER(1,1)=2\nNB_FIBERS(1)=1\n")
    with pytest.raises(InputError, match=r"f.mac:3: FIBER\(3, 1, 1\) lies beyond"):
        read_fibers(f)
    f.write_text("FIBER(1,1,1)=5\nFIBER(1,1,1)=6\n")
    with pytest.raises(InputError, match=r"f.mac:2: .*assigned twice"):
        read_fibers(f)
    f.write_text("FIBER(1,1,1=5\n")
    with pytest.raises(InputError, match=r"f.mac:1: malformed FIBER"):
        read_fibers(f)
    a = tmp_path / "x.art"
    a.write_text('artisynth.core.mechmodels.MuscleExciter\n[ targets=[\n    b/2/e/1\n    b/2/q/1\n  ]\n  name="X"\n]\n')
    with pytest.raises(InputError, match=r"x.art:4: target 'b/2/q/1'"):
        read_exciter_file(a)
    a.write_text('artisynth.core.mechmodels.MuscleExciter\n[ targets=[ b/3/f/7 b/4 ]\n  gains=[ 0.5 2 ]\n  name="Y"\n]\n')
    ex = read_exciter_file(a)
    assert ex.name == "Y" and [(t.bundle, t.kind, t.index, t.gain) for t in ex.targets] == [
        (3, "fibre", 7, 0.5), (4, "bundle", -1, 2.0)]


def test_tongue_folder_errors(tmp_path, airway_data):
    import shutil

    dst = tmp_path / "air"
    shutil.copytree(airway_data / "tongue", dst / "tongue")
    elem = dst / "tongue" / "tongue.elem"
    lines = elem.read_text().splitlines(True)
    lines[4] = lines[4][:6] + "  9999" + lines[4][12:]
    elem.write_text("".join(lines))
    with pytest.raises(InputError, match=r"tongue.elem:5: element 5: unknown node id 9999"):
        load_tongue(dst)
    shutil.copy(airway_data / "tongue" / "tongue.elem", elem)
    (dst / "tongue" / "hyoidAttachmentsPartial.txt").write_text("6 14 950\n")
    with pytest.raises(InputError, match=r"hyoidAttachmentsPartial.txt:1: node index 950"):
        load_tongue(dst)
    with pytest.raises(InputError, match="not found"):
        load_tongue(tmp_path / "nowhere")


def test_exciter_matrices_and_jacobians(tongue):
    from warpskin.io.artisynth import exciter_matrices
    from warpskin.io.volume import hex_jacobian_dets

    M = exciter_matrices(tongue)
    B, F, E, so = M["bundle"], M["fibre"], M["element"], M["segment_offsets"]
    assert B.shape == (21, 26) and F.shape == (1574, 26) and E.shape == (874, 26)
    # bilateral exciter k drives bundles (2k, 2k+1) with gain 1; SL drives bundle 20 only
    ref = np.zeros((21, 26))
    for k in range(10):
        ref[2 * k, k] = ref[2 * k + 1, k] = 1
    ref[20, 10] = 1
    assert np.array_equal(B, ref)
    assert F[:, 0].sum() == 256  # GGP: 128 + 128 segments
    j = [e.name for e in tongue.exciters].index("SL_L")
    rows = np.nonzero(F[:, j])[0]
    assert np.array_equal(rows, so[20] + np.arange(108))
    # overlap of SL_L and SL_R: the midline fascicles 10-11 (fibres 90-107)
    k = [e.name for e in tongue.exciters].index("SL_R")
    assert np.array_equal(np.nonzero(F[:, j] * F[:, k])[0], so[20] + np.arange(90, 108))
    # element-descriptor exciters reach no fibre
    assert F[:, 11:].sum() == 216
    # every hex of the rest mesh has a positive Jacobian at all 8 Gauss points
    assert (hex_jacobian_dets(tongue.rest_points, tongue.hexes) > 0).all()


def test_load_airway(airway_data):
    from warpskin.io.artisynth import load_airway

    a = load_airway(airway_data, demo="xsection")
    assert a.soft_palate is None and "palate" in a.rigid and "pharynx" not in a.rigid
    assert a.skin_masters == ["tongue", "maxilla", "jaw", "palate", "face"]
    assert len(a.skin.points) == 8064 and a.centreline.shape == (11, 3)
    with pytest.raises(InputError, match="demo"):
        load_airway(airway_data, demo="other")
