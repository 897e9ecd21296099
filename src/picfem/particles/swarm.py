"""Swarms: particles with positions, owning cells, materials and a viscosity table."""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from ..fem.mapping import map_cell_points
from ..mesh.locate import inverse_map, locate_points
from ..mesh.structured import Mesh
from .layouts import layout_points

__all__ = ["Swarm", "make_swarm", "swarm_from_positions", "relocate_swarm", "check_material_viscosity",
           "swarm_from_located"]


def check_material_viscosity(table) -> np.ndarray:
    """The per-material viscosity table as a float array, or a clear error."""
    t = np.asarray(table, dtype=float)
    if t.ndim != 1 or len(t) == 0:
        raise ValueError("material viscosity must be a non-empty 1-D table, one value per material")
    bad = ~(np.isfinite(t) & (t > 0))
    if bad.any():
        i = int(np.nonzero(bad)[0][0])
        raise ValueError(f"particle viscosity must be positive and finite; material {i} has {t[i]!r}")
    return t


@dataclass(frozen=True, eq=False)
class Swarm:
    """Particles sorted by cell.

    Attributes
    ----------
    mesh : Mesh
    positions : (n_p, 2) ndarray
    cell : (n_p,) ndarray of int
        Owning cell, non-decreasing.
    local : (n_p, 2) ndarray
        Reference coordinates in the owning cell.
    material : (n_p,) ndarray of int
    material_viscosity : (n_materials,) ndarray
    particle_viscosity : (n_p,) ndarray or None
        Each particle's own viscosity, for a model with a viscosity field
        instead of materials (then every particle is of material 0).
    """

    mesh: Mesh
    positions: np.ndarray
    cell: np.ndarray
    local: np.ndarray
    material: np.ndarray
    material_viscosity: np.ndarray
    particle_viscosity: np.ndarray | None = None

    @property
    def n_particles(self) -> int:
        return len(self.cell)

    @property
    def n_materials(self) -> int:
        return len(self.material_viscosity)

    @property
    def viscosity(self) -> np.ndarray:
        """(n_p,) viscosity of each particle."""
        if self.particle_viscosity is not None:
            return self.particle_viscosity
        return self.material_viscosity[self.material]

    @cached_property
    def position_tree(self):
        """A KD-tree of the particles' positions (``scipy.spatial.cKDTree``), built once per swarm.

        The Gauss means query it around the quadrature points of mixed cells;
        a study runs eight of them on one swarm.
        """
        from scipy.spatial import cKDTree  # here, not at import: most commands never search the particles

        return cKDTree(self.positions)

    @cached_property
    def counts(self) -> np.ndarray:
        """(n_cells,) particles per cell."""
        return np.bincount(self.cell, minlength=self.mesh.n_cells)

    @cached_property
    def start(self) -> np.ndarray:
        """(n_cells + 1,) offsets: cell ``c`` holds particles ``start[c]:start[c+1]``."""
        return np.concatenate([[0], np.cumsum(self.counts)])

    @cached_property
    def material_counts(self) -> np.ndarray:
        """(n_cells, n_materials) particles of each material per cell."""
        m = self.n_materials
        return np.bincount(self.cell * m + self.material, minlength=self.mesh.n_cells * m).reshape(-1, m)

    def mixed_cells(self) -> np.ndarray:
        """(n_cells,) bool: cells holding particles of more than one material."""
        return (self.material_counts > 0).sum(axis=1) > 1

    def padded(self) -> np.ndarray:
        """(n_cells, max_count) particle indices per cell, -1 where a cell has fewer."""
        counts = self.counts
        width = int(counts.max())
        slot = np.arange(self.n_particles) - self.start[self.cell]
        out = np.full((self.mesh.n_cells, width), -1, dtype=np.int64)
        out[self.cell, slot] = np.arange(self.n_particles)
        return out

    def require_every_cell(self, scheme: str) -> None:
        """Raise if a cell holds no particle (a scheme cannot give it a viscosity)."""
        empty = np.nonzero(self.counts == 0)[0]
        if len(empty):
            raise ValueError(
                f"{scheme}: {len(empty)} cell(s) hold no particles, first cell {empty[0]}; "
                "every cell needs at least one particle (raise --ppc or reseed)"
            )


def swarm_from_located(mesh, positions, cell, local, material, table, particle_viscosity=None) -> Swarm:
    """A swarm of particles already located in ``mesh`` (``cell``, ``local``), sorted by cell as a Swarm keeps them.

    Parameters
    ----------
    positions, local : (n_p, 2) ndarray
    cell, material : (n_p,) ndarray of int
    table : (n_materials,) ndarray
        Each material's viscosity.
    particle_viscosity : (n_p,) ndarray, optional
        A viscosity per particle (models with a viscosity field).
    """
    order = np.argsort(cell, kind="stable")
    return Swarm(mesh, positions[order], cell[order], local[order], material[order], table,
                 None if particle_viscosity is None else particle_viscosity[order])


def relocate_swarm(swarm: Swarm, mesh: Mesh) -> Swarm:
    """The same particles on ``mesh``, a moved copy of ``swarm.mesh`` (same topology).

    Particles of cells whose nodes did not move keep their cell and reference
    coordinates; the others are found again, first in their old cell, then anywhere.
    """
    touched = np.any(mesh.nodes != swarm.mesh.nodes, axis=1)[swarm.mesh.cells].any(axis=1)
    idx = np.nonzero(touched[swarm.cell])[0]
    cell, local = swarm.cell.copy(), swarm.local.copy()
    if len(idx):
        xi, conv = inverse_map(mesh.cell_coords[cell[idx]], mesh.element, swarm.positions[idx], start=local[idx],
                               restarts=False)
        inside = conv & np.all(np.abs(xi) <= 1 + 1e-10, axis=1)
        local[idx[inside]] = np.clip(xi[inside], -1.0, 1.0)
        rest = idx[~inside]
        if len(rest):
            cell[rest], local[rest] = locate_points(mesh, swarm.positions[rest])
    return swarm_from_located(mesh, swarm.positions, cell, local, swarm.material, swarm.material_viscosity,
                         swarm.particle_viscosity)


def swarm_from_positions(mesh: Mesh, positions, material, material_viscosity) -> Swarm:
    """A swarm from arbitrary particle positions, located in the mesh.

    Raises
    ------
    ValueError
        For particles outside the domain, material indices outside the table,
        or a viscosity that is not positive and finite.
    """
    table = check_material_viscosity(material_viscosity)
    positions = np.asarray(positions, dtype=float)
    material = np.asarray(material, dtype=np.int64)
    if material.shape != (len(positions),):
        raise ValueError(f"material must have one entry per particle ({len(positions)}), got {material.shape}")
    if len(material) and (material.min() < 0 or material.max() >= len(table)):
        raise ValueError(f"material indices must lie in 0..{len(table) - 1}")
    cell, local = locate_points(mesh, positions)
    return swarm_from_located(mesh, positions, cell, local, material, table)


def make_swarm(problem, *, ppc: int = 32, layout: str = "spacefiller", seed: int = 0) -> Swarm:
    """Fill every cell of ``problem.mesh`` with particles; materials from the model geometry."""
    mesh = problem.mesh
    table = check_material_viscosity(problem.material_viscosity)
    local = layout_points(layout, ppc, mesh.n_cells, seed)
    n = local.shape[1]
    cell = np.repeat(np.arange(mesh.n_cells), n)
    positions = map_cell_points(mesh.cell_coords, mesh.element, local).reshape(-1, 2)
    local = np.ascontiguousarray(local.reshape(-1, 2))
    material = np.asarray(problem.material_at(positions), dtype=np.int64)
    field = None
    if getattr(problem, "viscosity_at", None) is not None:
        field = np.asarray(problem.viscosity_at(positions), dtype=float)
        bad = ~(np.isfinite(field) & (field > 0))
        if field.shape != (len(positions),) or bad.any():
            i = int(np.argmax(bad)) if field.shape == (len(positions),) else 0
            raise ValueError(f"the model's viscosity field must be positive and finite at every particle; "
                             f"at ({positions[i, 0]:.6g}, {positions[i, 1]:.6g}) it is {field.ravel()[i]!r}")
    return Swarm(mesh, positions, cell, local, material, table, field)
