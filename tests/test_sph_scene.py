"""The dam-break scene: runs, records particles, and its early surge front follows Martin & Moyce."""

import numpy as np

from warpskin.recorder import Recorder


class MemoryRecorder(Recorder):
    def __init__(self):
        self.points = {}
        self.values = []

    def add_points(self, path, *, radius=0.001, color=None):
        self.points[path] = []

    def set_points(self, path, points, time, **values):
        self.points[path].append((time, np.asarray(points), values))

    def set_value(self, path, name, value, time):
        self.values.append((path, name, value, time))


def test_dam_break_front_and_output(wp, tmp_path):
    from warpskin.scenes.dam_break import MARTIN_MOYCE, SCENE

    csv = tmp_path / "front.csv"
    sc = SCENE(cells=6, depth_cells=3, front_csv=str(csv))
    rec = MemoryRecorder()
    sc.setup(rec)
    sc.record(rec, 0.0)
    for _ in range(12):  # t = 0.06 s, T ≈ 1.1
        sc.step(0.005)
        sc.record(rec, sc.time)
    frames = rec.points["water"]
    assert len(frames) == 13 and frames[-1][1].shape == (sc.solver.n, 3)
    assert set(frames[-1][2]) == {"velocity", "pressure"}
    f = sc.front_table()
    assert np.all(np.diff(f[:, 3]) >= -1e-9)  # the front only advances
    z_exp = np.interp(f[-1, 1], MARTIN_MOYCE[:, 0], MARTIN_MOYCE[:, 1])
    assert abs(f[-1, 3] - z_exp) < 0.3, (f[-1], z_exp)
    summary = sc.summary()
    assert summary["leaks"] == 0 and summary["points"] >= 2
    table = np.loadtxt(csv, delimiter=",", skiprows=1)
    np.testing.assert_allclose(table, f, rtol=1e-5)
