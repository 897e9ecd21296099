"""The reference comparison's figures: which nodes each 'away' figure leaves out."""

import numpy as np
import pytest

from picfem.analysis.compare import StoredRun, compare
from picfem.mesh import box_mesh


class _Reference:
    """A reference whose stress is zero everywhere."""

    name = "zero"
    summary: dict = {}

    def stress_at(self, xy):
        return np.zeros((len(xy), 3))


def _run(stress_of):
    mesh = box_mesh(40, 20, bounds=(-40.0, 40.0, -10.0, 10.0))
    return StoredRun("test", {"shape": [40, 20], "tips": [[0.0, 0.0]]}, mesh, stress_of(mesh.nodes))


def test_corners_and_tips_left_out():
    # tau_xy of 1 within 5 km of the box's corners, of 2 within 5 km of the tip, zero elsewhere; radius 6 km
    def stress(xy):
        s = np.zeros((len(xy), 3))
        corner = np.min([np.hypot(xy[:, 0] - cx, xy[:, 1] - cy) for cx in (-40, 40) for cy in (-10, 10)], axis=0)
        s[corner < 5.0, 2] = 1.0
        s[np.hypot(*xy.T) < 5.0, 2] = 2.0
        return s

    run = _run(stress)
    d = compare(run, _Reference(), tip_radius=6.0)["difference"]
    corner = np.min([np.hypot(run.mesh.nodes[:, 0] - cx, run.mesh.nodes[:, 1] - cy)
                     for cx in (-40, 40) for cy in (-10, 10)], axis=0)
    away = np.hypot(*run.mesh.nodes.T) > 6.0
    assert d["rms_away_from_tips"]["sxy"] == pytest.approx(np.sqrt(np.mean((corner[away] < 5.0).astype(float))))
    assert d["rms_away_from_tips_and_corners"]["sxy"] == 0.0
    assert d["rms"]["sxy"] > d["rms_away_from_tips"]["sxy"] > 0.0
