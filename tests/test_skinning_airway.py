"""Real data: the ArtiSynth airway skin on the jaw, maxilla and tongue FEM (skips without the data)."""

import numpy as np
from scipy.spatial.transform import Rotation

from warpskin.io.artisynth import load_tongue
from warpskin.io.trimesh import TriMesh, read_obj
from warpskin.skinning import FemMaster, Skin, compute_skin_weights

# jaw rest pose consistent with the tongue rest file (README 6.1), in metres
JAW_R = np.array([[0.9995947, 0, 0.0284695], [0, 1, 0], [-0.0284695, 0, 0.9995947]])
JAW_T = np.array([-1.5995, 0, 2.5915]) * 1e-3


def test_airway_skin_follows_jaw_and_stays_with_maxilla(wp, airway_data):
    skin_mesh = read_obj(airway_data / "airway/badinairwaylips_morphed_n.obj")
    jaw_file = read_obj(airway_data / "jaw/ubcjaw_symmetric_teethsmoothed.obj")
    jaw = TriMesh(jaw_file.points @ JAW_R.T + JAW_T, jaw_file.faces, name="jaw")
    maxilla = read_obj(airway_data / "maxilla/ubcmaxilla_symmetric_teethsmoothed.obj")
    tongue = load_tongue(airway_data, exciter_files=False)
    nodes = tongue.rest_points
    assert len(skin_mesh.points) == 8064

    weights = compute_skin_weights(
        skin_mesh.points,
        frame_meshes=[jaw, maxilla],
        fems=[FemMaster(nodes, tongue.hexes, name="tongue")],
        num_points=len(nodes),
        method="inverse-square",
        connection="element",
    )
    assert np.allclose(weights.frame_weight_matrix().sum(1) + weights.base_weight + _point_weight(weights), 1.0, atol=1e-6)

    # condyle axis: through the top of the two condyles (most superior posterior jaw points), along y
    pj = jaw.points
    tops = []
    for side in (-1, 1):
        sel = (pj[:, 1] * side > 0.03) & (pj[:, 0] > 0.118)
        tops.append(pj[sel][np.argmax(pj[sel][:, 2])])
    pivot = 0.5 * (tops[0] + tops[1])
    open_rot = Rotation.from_rotvec([0.0, -np.radians(10.0), 0.0])  # chin down (+x posterior, +z up)
    T0 = np.array([[*pivot, 0, 0, 0, 1.0], [0, 0, 0, 0, 0, 0, 1.0]])
    T = T0.copy()
    T[0, 3:] = open_rot.as_quat()
    chin = pj[np.argmin(pj[:, 2])]
    assert open_rot.apply(chin - pivot)[2] + pivot[2] < chin[2]  # the rotation opens the jaw

    skin = Skin(skin_mesh.points, weights, frame_rest_poses=T0, point_rest_positions=nodes, faces=skin_mesh.faces)
    x = skin.positions(T, nodes)
    p0 = skin_mesh.points
    jaw_motion = open_rot.apply(p0 - pivot) + pivot - p0
    moved = np.linalg.norm(x - p0, axis=1)
    W = weights.frame_weight_matrix()
    # other masters are at rest, so with linear blending x − p0 = w_jaw (ΔT_jaw p0 − p0) exactly
    assert np.abs(x - p0 - W[:, :1] * jaw_motion).max() < 2e-6
    near_jaw = W[:, 0] > 0.5
    near_max = W[:, 1] > 0.9
    assert near_jaw.sum() > 300 and near_max.sum() > 300
    # skin near the jaw follows it; skin near the maxilla stays
    follow = moved[near_jaw] / np.linalg.norm(jaw_motion[near_jaw], axis=1)
    assert np.median(follow) > 0.6 and np.median(moved[near_jaw]) > 2e-3
    assert (moved[near_max] <= 0.1 * np.linalg.norm(jaw_motion[near_max], axis=1) + 1e-9).all()
    print(
        f"airway: {near_jaw.sum()} vertices near the jaw move {1e3 * np.median(moved[near_jaw]):.2f} mm (median, "
        f"{np.median(follow):.2f} of the jaw's motion); {near_max.sum()} near the maxilla {1e3 * np.median(moved[near_max]):.3f} mm"
    )


def _point_weight(weights):
    v = np.repeat(np.arange(weights.num_vertices), np.diff(weights.start))
    out = np.zeros(weights.num_vertices)
    sel = weights.master < 0
    np.add.at(out, v[sel], weights.weight[sel])
    return out
