import numpy as np
import pytest

from picfem.fem import Q1, Q2, composite_rule, element_by_name, gauss_legendre

ELEMENTS = [Q1, Q2]
rng = np.random.default_rng(0)


@pytest.mark.parametrize("el", ELEMENTS, ids=lambda e: e.name)
def test_partition_of_unity_and_gradient_sum(el):
    pts = rng.uniform(-1, 1, (50, 2))
    assert np.allclose(el.values(pts).sum(axis=1), 1.0, atol=1e-14)
    assert np.allclose(el.gradients(pts).sum(axis=1), 0.0, atol=1e-13)


@pytest.mark.parametrize("el", ELEMENTS, ids=lambda e: e.name)
def test_nodality(el):
    assert np.allclose(el.values(el.nodes), np.eye(el.n_basis), atol=1e-14)


@pytest.mark.parametrize("el", ELEMENTS, ids=lambda e: e.name)
def test_gradients_match_finite_differences(el):
    pts = rng.uniform(-0.9, 0.9, (20, 2))
    h = 1e-6
    g = el.gradients(pts)
    for k in range(2):
        e = np.zeros(2)
        e[k] = h
        fd = (el.values(pts + e) - el.values(pts - e)) / (2 * h)
        assert np.allclose(g[..., k], fd, atol=1e-8)


def test_corner_order_is_counter_clockwise():
    assert np.array_equal(Q1.nodes, [[-1, -1], [1, -1], [1, 1], [-1, 1]])
    assert np.array_equal(Q2.nodes[:4], Q1.nodes)
    assert np.array_equal(Q2.nodes[8], [0, 0])


def test_unknown_element_lists_valid_names():
    with pytest.raises(ValueError, match="Q1"):
        element_by_name("P2")


def _monomial_integral(a, b):
    ia = 0.0 if a % 2 else 2.0 / (a + 1)
    ib = 0.0 if b % 2 else 2.0 / (b + 1)
    return ia * ib


@pytest.mark.parametrize("n", [1, 2, 3, 5])
def test_gauss_exact_up_to_degree_2n_minus_1(n):
    rule = gauss_legendre(n)
    x, y = rule.points.T
    for a in range(2 * n):
        for b in range(2 * n):
            assert rule.weights @ (x**a * y**b) == pytest.approx(_monomial_integral(a, b), abs=1e-13)
    # and not beyond: x^(2n) is integrated wrongly
    assert abs(rule.weights @ x ** (2 * n) - _monomial_integral(2 * n, 0)) > 1e-6


def test_composite_rule_exactness_and_weights():
    rule = composite_rule(4, 2)
    assert rule.n_qp == 64
    assert rule.weights.sum() == pytest.approx(4.0)
    x, y = rule.points.T
    assert rule.weights @ (x**3 * y**2) == pytest.approx(0.0, abs=1e-14)
    assert rule.weights @ (x**2 * y**2) == pytest.approx(4 / 9)
    # a step function is integrated with error of order the sub-cell size
    step = (x > 0.3).astype(float)
    assert abs(rule.weights @ step - 2 * 0.7) < 2 * 0.5


def test_bad_quadrature_count():
    with pytest.raises(ValueError):
        gauss_legendre(0)
