import numpy as np
import pytest
import scipy.sparse as sp

from picfem.stokes import linsolve
from picfem.stokes.linsolve import SingularSystemError, available_solvers, factorize


def _spd(n, seed, scale=1.0):
    # a 2-D Laplacian plus a random positive diagonal: SPD, one pattern for every seed
    rng = np.random.default_rng(seed)
    T = sp.diags([-np.ones(n - 1), 2 * np.ones(n), -np.ones(n - 1)], [-1, 0, 1])
    I = sp.identity(n)
    A = sp.kron(T, I) + sp.kron(I, T) + sp.diags(rng.uniform(0.1, 2.0, n * n))
    return sp.csr_matrix(A * scale)


@pytest.mark.skipif("pardiso" not in available_solvers(), reason="pypardiso not installed")
def test_pardiso_reuses_the_analysis_of_a_pattern_and_stays_exact():
    linsolve.release_analyses()
    b = np.random.default_rng(0).normal(size=30 * 30)
    for seed in range(6):  # same pattern, new values each time
        A = _spd(30, seed, scale=10.0**seed)
        x = factorize(A, "pardiso").solve(b)
        assert np.linalg.norm(A @ x - b) <= 1e-12 * np.linalg.norm(b)
    assert linsolve.kept_state()["kept_analyses"] == 1
    # more patterns than are kept: the oldest analysis is freed, answers stay right
    for n in range(10, 10 + 2 * linsolve.ANALYSES_KEPT):
        A = _spd(n, 1)
        bn = np.ones(n * n)
        x = factorize(A, "pardiso").solve(bn)
        assert np.linalg.norm(A @ x - bn) <= 1e-12 * np.linalg.norm(bn)
    assert linsolve.kept_state()["kept_analyses"] == linsolve.ANALYSES_KEPT
    # two live factors of one pattern do not share a handle
    A1, A2 = _spd(12, 1), _spd(12, 2)
    f1, f2 = factorize(A1, "pardiso"), factorize(A2, "pardiso")
    b = np.ones(144)
    assert np.allclose(A1 @ f1.solve(b), b, atol=1e-12) and np.allclose(A2 @ f2.solve(b), b, atol=1e-12)
    linsolve.release_analyses()
    assert linsolve.kept_state()["kept_analyses"] == 0


@pytest.mark.skipif("pardiso" not in available_solvers(), reason="pypardiso not installed")
def test_pardiso_orders_a_one_off_by_minimum_degree_and_keeps_no_analysis():
    linsolve.release_analyses()
    b = np.random.default_rng(1).normal(size=40 * 40)
    A = _spd(40, 0)
    once = factorize(A, "pardiso", one_off=True)
    again = factorize(A, "pardiso")
    assert once._solver.get_iparm(2) == 0 and again._solver.get_iparm(2) == 2  # minimum degree; METIS
    x1, x2 = once.solve(b), again.solve(b)
    assert np.linalg.norm(A @ x1 - b) <= 1e-12 * np.linalg.norm(b) and np.allclose(x1, x2, rtol=1e-12, atol=1e-14)
    del once, again
    assert linsolve.kept_state()["kept_analyses"] == 1  # the one-off's analysis was not kept
    linsolve.release_analyses()


@pytest.mark.skipif("pardiso" not in available_solvers(), reason="pypardiso not installed")
def test_a_quasi_definite_matrix_is_factorised_without_matching_and_solved_exactly():
    # [[H, B^T], [B, -G]], H and G positive definite: an LDL^T in any order, so no scaling or matching
    rng = np.random.default_rng(3)
    H = _spd(20, 0)
    Bq = sp.random(60, 400, density=0.05, random_state=4, format="csr")
    G = sp.diags(rng.uniform(1e-4, 1e-2, 60))
    K = sp.bmat([[H, Bq.T], [Bq, -G]], format="csr")
    b = rng.normal(size=460)
    fac = factorize(sp.triu(K, format="csr"), "pardiso", upper=True, indefinite=True, quasi_definite=True)
    assert fac._solver.get_iparm(11) == 0 and fac._solver.get_iparm(13) == 0
    assert np.linalg.norm(K @ fac.solve(b) - b) <= 1e-10 * np.linalg.norm(b)
    full = factorize(sp.triu(K, format="csr"), "pardiso", upper=True, indefinite=True)  # a saddle point's rule
    assert full._solver.get_iparm(11) == 1 and full._solver.get_iparm(13) == 1


@pytest.mark.skipif("pardiso" not in available_solvers(), reason="pypardiso not installed")
def test_pardiso_empty_row_is_singular():
    A = sp.csr_matrix(np.diag([1.0, 0.0, 2.0]))
    A.eliminate_zeros()
    with pytest.raises(SingularSystemError, match="singular"):
        factorize(A, "pardiso")


def test_matrix_pattern_assembles_the_free_block_and_its_triangle():
    from picfem.models import build_problem
    from picfem.stokes import discretise
    from picfem.fem.sparse import assemble_kept, assemble_matrix, matrix_pattern

    disc = discretise(build_problem("simple-shear", element="Q2", n=5).mesh)  # periodic: shared nodes
    dofs, n = disc.velocity_dofs, disc.n_velocity_dofs
    rng = np.random.default_rng(3)
    local = rng.normal(size=(len(dofs), dofs.shape[1], dofs.shape[1]))
    local = local + local.transpose(0, 2, 1)
    keep = rng.random(n) > 0.2
    full = assemble_matrix(dofs, local, n)[keep][:, keep]
    for upper in (False, True):
        A = matrix_pattern(dofs, n, keep, upper=upper).assemble(local)
        ref = sp.triu(full) if upper else full
        assert A.shape == ref.shape and A.has_sorted_indices
        assert abs(A - ref).max() <= 1e-13 * abs(ref).max()
        # summed at once (a first assembly): the same matrix with the same structure
        B = assemble_kept(dofs, local, n, keep, upper=upper)
        assert np.array_equal(B.indptr, A.indptr) and np.array_equal(B.indices, A.indices)
        assert abs(B - ref).max() <= 1e-13 * abs(ref).max()
    U = matrix_pattern(dofs, n, keep, upper=True).assemble(local)
    x = rng.normal(size=U.shape[0])
    assert np.allclose(linsolve.symmetric_matvec(U, x), full @ x, rtol=1e-13, atol=1e-12)


def test_a_one_off_assembly_builds_no_pattern_and_gives_the_same_matrix():
    from picfem.models import build_problem
    from picfem.stokes import discretise

    disc = discretise(build_problem("solcx", n=6).mesh)
    free = np.ones(disc.n_velocity_dofs, dtype=bool)
    free[:7] = False
    dofs = disc.velocity_dofs
    local = np.random.default_rng(0).normal(size=(len(dofs), dofs.shape[1], dofs.shape[1]))
    once = disc.assemble_velocity(free, local, one_off=True)
    assert not disc._patterns
    kept = disc.assemble_velocity(free, local)
    assert len(disc._patterns) == 1
    assert np.array_equal(once.indices, kept.indices) and np.array_equal(once.indptr, kept.indptr)
    assert abs(once - kept).max() <= 1e-13 * abs(once).max()


def test_matrix_free_residuals_give_the_same_solution(monkeypatch):
    from picfem.models import run_model
    from picfem.stokes import augmented as S
    from picfem.stokes.assembly import viscous_apply, viscous_local

    a = run_model("solcx", element="Q2", n=6, param=0.35, viscosity="Direct")
    monkeypatch.setattr(S, "KEEP_CELL_MATRICES_BYTES", 0)
    b = run_model("solcx", element="Q2", n=6, param=0.35, viscosity="Direct")
    assert np.allclose(a.solution.velocity, b.solution.velocity, rtol=0, atol=1e-13)
    assert b.summary["div_residual"] < 1e-12
    d = a.solution.disc
    u = np.random.default_rng(0).normal(size=d.velocity_dofs.shape)
    eta = a.solution.eta_qp
    ref = (viscous_local(d, eta) @ u[:, :, None])[:, :, 0]
    assert np.allclose(viscous_apply(d, eta, u), ref, rtol=0, atol=1e-12 * abs(ref).max())


@pytest.mark.skipif("pardiso" not in available_solvers(), reason="pypardiso not installed")
def test_pardiso_without_its_library_says_so_not_singular(monkeypatch):
    import pypardiso

    def no_library(*args, **kwargs):
        raise OSError("libmkl_rt.so: cannot open shared object file")

    linsolve.release_analyses(handles=True)
    monkeypatch.setattr(pypardiso, "PyPardisoSolver", no_library)
    with pytest.raises(OSError, match="MKL library could not be loaded.*--solver superlu"):
        factorize(_spd(5, 0), "pardiso")


@pytest.mark.parametrize("element", ["Q1", "Q2"])
def test_viscous_matrices_of_a_uniform_mesh_equal_the_cell_by_cell_ones(element):
    from picfem.models import build_problem
    from picfem.stokes import discretise
    from picfem.stokes.assembly import _viscous_kernel, viscous_local

    disc = discretise(build_problem("solcx", element=element, n=6).mesh)
    assert disc.mesh.uniform_cells
    eta = np.random.default_rng(2).uniform(1.0, 1e3, (disc.mesh.n_cells, disc.n_qp))
    per_cell = _viscous_kernel(np.ascontiguousarray(disc.qp.dN), eta * disc.qp.dV)
    fast = viscous_local(disc, eta)
    assert fast.shape == per_cell.shape
    assert np.abs(fast - per_cell).max() <= 1e-13 * np.abs(per_cell).max()


@pytest.mark.skipif("pardiso" not in available_solvers(), reason="pypardiso not installed")
def test_warm_up_loads_pardiso_once_and_never_raises(monkeypatch):
    import pypardiso

    linsolve.release_analyses(handles=True)
    linsolve.warm_up("superlu")  # another back-end: nothing to load
    assert linsolve.kept_state() == {"blank_handles": 0, "kept_analyses": 0}
    linsolve.warm_up()
    assert linsolve.kept_state() == {"blank_handles": 1, "kept_analyses": 0}  # the handle back, its factor freed
    linsolve.release_analyses(handles=True)

    def no_library(*args, **kwargs):
        raise OSError("libmkl_rt.so: cannot open shared object file")

    monkeypatch.setattr(pypardiso, "PyPardisoSolver", no_library)
    linsolve.warm_up()  # the real factorisation will say so
    with pytest.raises(OSError, match="MKL library could not be loaded"):
        factorize(_spd(5, 0), "pardiso")


@pytest.mark.parametrize("element", ["Q1", "Q2"])
def test_gradients_and_loads_of_a_uniform_mesh_equal_the_cell_by_cell_ones(element):
    from picfem.fem.mapping import gradient
    from picfem.models import build_problem
    from picfem.stokes import discretise
    from picfem.stokes.assembly import load_local

    disc = discretise(build_problem("solcx", element=element, n=6).mesh)
    dN = disc.qp.dN
    assert dN.strides[0] == 0  # broadcast from the first cell
    rng = np.random.default_rng(4)
    nodal = rng.normal(size=(disc.mesh.n_cells, dN.shape[2], 2))
    per_cell = np.swapaxes(nodal, 1, 2)[:, None] @ np.ascontiguousarray(dN)
    fast = gradient(nodal, dN)
    assert fast.shape == per_cell.shape and np.abs(fast - per_cell).max() <= 1e-13 * np.abs(per_cell).max()
    assert np.array_equal(gradient(nodal, np.ascontiguousarray(dN)), per_cell)  # a distorted mesh's path
    f = rng.normal(size=(disc.mesh.n_cells, disc.n_qp, 2))
    wN = np.ascontiguousarray(disc.qp.dV)[:, :, None] * disc.qp.N[None]
    want = (np.swapaxes(wN, 1, 2) @ f).reshape(disc.mesh.n_cells, -1)
    got = load_local(disc, f)
    assert got.shape == want.shape and np.abs(got - want).max() <= 1e-13 * np.abs(want).max()


def test_a_single_run_keeps_numpy_blas_on_one_thread(monkeypatch):
    from threadpoolctl import ThreadpoolController, threadpool_info

    from picfem.models.run import numpy_blas_on_one_thread

    def threads(api):
        return [d["num_threads"] for d in threadpool_info() if d["internal_api"] == api]

    def threadpool_limits(limits):
        return ThreadpoolController().select(internal_api="openblas").limit(limits=limits["openblas"])

    monkeypatch.delenv("OPENBLAS_NUM_THREADS", raising=False)
    with threadpool_limits(limits={"openblas": 2}):
        with numpy_blas_on_one_thread():
            inside = threads("openblas")
        assert threads("openblas") == [2] * len(inside)  # restored afterwards
    assert inside and set(inside) == {1}
    monkeypatch.setenv("OPENBLAS_NUM_THREADS", "2")  # the user's say goes
    with threadpool_limits(limits={"openblas": 2}):
        with numpy_blas_on_one_thread():
            assert set(threads("openblas")) == {2}


@pytest.mark.skipif("pardiso" not in available_solvers(), reason="pypardiso not installed")
def test_factorisations_from_several_threads_at_once_give_the_serial_answers():
    from concurrent.futures import ThreadPoolExecutor

    linsolve.release_analyses()
    # two patterns, several matrices of each: threads take, keep and return analyses at once
    mats = [_spd(20 + (i % 2), i, scale=1.0 + i) for i in range(12)]
    rhs = [np.random.default_rng(i).normal(size=A.shape[0]) for i, A in enumerate(mats)]
    serial = [factorize(A, "pardiso").solve(b) for A, b in zip(mats, rhs)]

    def solve(i):
        f = factorize(mats[i], "pardiso")
        x = f.solve(rhs[i])
        f.release()
        return x

    for _ in range(3):
        with ThreadPoolExecutor(4) as pool:
            threaded = list(pool.map(solve, range(len(mats))))
        for A, b, x, y in zip(mats, rhs, threaded, serial):
            assert np.linalg.norm(A @ x - b) <= 1e-12 * np.linalg.norm(b)
            assert np.allclose(x, y, rtol=1e-10, atol=1e-13)
    state = linsolve.kept_state()
    assert state["kept_analyses"] <= linsolve.ANALYSES_KEPT
    linsolve.release_analyses()


def test_stokes_solves_from_several_threads_at_once_match_one_at_a_time():
    from concurrent.futures import ThreadPoolExecutor

    from picfem.models import run_model

    cases = [("solcx", 0.1), ("solcx", 0.9), ("simple-shear", 0.35), ("simple-shear", 0.75)]
    serial = [run_model(m, n=15, param=a).summary["errors"]["rms"] for m, a in cases]
    with ThreadPoolExecutor(4) as pool:
        threaded = list(pool.map(lambda c: run_model(c[0], n=15, param=c[1]).summary["errors"]["rms"], cases))
    for s, t in zip(serial, threaded):
        for k in ("vx", "sxy"):
            assert abs(s[k] - t[k]) <= 1e-10 * abs(s[k])
