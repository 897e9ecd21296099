"""The paper's qualitative findings on single runs (its Fig. 2, 3c-d and 6), at reduced size."""

import numpy as np
import pytest

from picfem.models import run_model


def max_sxy(model, n, param, viscosity, recovery="nodal", ppc=32):
    return run_model(model, n=n, param=param, viscosity=viscosity, recovery=recovery,
                     ppc=ppc).summary["errors"]["max_normalised"]["sxy"]


def test_fig2_gauss_hm_error_falls_with_distance_and_element_is_best():
    errs = [max_sxy("simple-shear", 75, 0.5, f"Gauss-Hm{d}") for d in (0.5, 1, 2, 4)]
    assert all(a > b for a, b in zip(errs, errs[1:])), errs
    element = max_sxy("simple-shear", 75, 0.5, "Element")
    node = max_sxy("simple-shear", 75, 0.5, "Node")
    assert element < 0.03 and node > 0.1


def test_fig6_distorted_element_worse_than_gauss_hm2_and_spr_helps():
    # at the paper's N = 133; on coarser meshes every scheme's maximum error exceeds 100 %
    element = max_sxy("simple-shear-distorted", 133, 0.8, "Element")
    hm2 = max_sxy("simple-shear-distorted", 133, 0.8, "Gauss-Hm2")
    hm2_spr = max_sxy("simple-shear-distorted", 133, 0.8, "Gauss-Hm2", "spr")
    assert element > hm2 > hm2_spr > 0.1


def test_fig3_particle_count_barely_changes_direct():
    a = run_model("simple-shear", n=33, param=0.35, viscosity="Direct", ppc=32).summary["errors"]["rms"]
    b = run_model("simple-shear", n=33, param=0.35, viscosity="Direct", ppc=128).summary["errors"]["rms"]
    assert b["vx"] == pytest.approx(a["vx"], rel=0.1)
    assert b["sxy"] == pytest.approx(a["sxy"], rel=0.1)


def test_fig3_l2_projection_worse_than_nodal_averaging_for_direct():
    rms = [np.mean([run_model("simple-shear", n=33, param=a, viscosity="Direct", recovery=r).summary["errors"]["rms"]
                    ["sxy"] for a in (0.1, 0.5, 0.9)]) for r in ("nodal", "l2")]
    assert rms[1] > 1.3 * rms[0]
