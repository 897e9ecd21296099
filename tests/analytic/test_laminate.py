import numpy as np
import pytest

from picfem.analytic import Laminate


@pytest.mark.parametrize("angle", [0.0, 10.0, 37.0, -60.0])
def test_laminate_velocity_and_traction_are_continuous_across_every_interface(angle):
    lam = Laminate(angle, [-0.3, 0.05, 0.4], [1.0, 1e-4, 3.0, 1e3], tau=2.0, e=0.7, pressure=0.5, origin=(0.2, -0.1))
    t, n = lam.t, lam.n
    along = np.linspace(-2, 2, 9)[:, None] * t
    for s in lam.offsets:
        on = lam.origin + s * n + along
        below, above = on - 1e-12 * n, on + 1e-12 * n  # the largest slope, 2e4, moves v by 4e-8
        assert np.all(lam.region(above) == lam.region(below) + 1)
        assert np.allclose(lam.velocity(below), lam.velocity(above), atol=1e-7)
        trac = [(-lam.pressure(p)[:, None, None] * np.eye(2) + lam.stress(p)) @ n for p in (below, above)]
        assert np.allclose(trac[0], trac[1], atol=1e-9)


def test_laminate_is_divergence_free_and_its_strain_rate_is_the_velocity_gradient():
    lam = Laminate(25.0, [0.0, 0.3], [2.0, 0.01, 5.0], tau=1.0, e=-0.4)
    rng = np.random.default_rng(3)
    xy = rng.uniform(-1, 1, (200, 2))
    xy = xy[np.abs(((xy - lam.origin) @ lam.n)[:, None] - lam.offsets[None]).min(axis=1) > 1e-3]
    h = 1e-6
    grad = np.stack([(lam.velocity(xy + h * e) - lam.velocity(xy - h * e)) / (2 * h) for e in np.eye(2)], axis=-1)
    edot = 0.5 * (grad + np.swapaxes(grad, 1, 2))
    assert np.abs(np.trace(edot, axis1=1, axis2=2)).max() < 1e-8
    assert np.abs(edot - lam.strain_rate(xy)).max() < 1e-7
    # the shear traction along the layers is tau in every layer
    tau_tn = np.einsum("i,nij,j->n", lam.t, lam.stress(xy), lam.n)
    assert np.allclose(tau_tn, 1.0, rtol=1e-12)


@pytest.mark.parametrize("bad", [dict(offsets=[0.2, 0.1], viscosities=[1, 1, 1]),
                                 dict(offsets=[0.0], viscosities=[1.0]),
                                 dict(offsets=[0.0], viscosities=[1.0, -2.0]),
                                 dict(offsets=[np.nan], viscosities=[1.0, 1.0])])
def test_laminate_refuses_bad_layers(bad):
    with pytest.raises(ValueError, match="laminate"):
        Laminate(10.0, **bad)
