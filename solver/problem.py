"""The DOLFINx finite-element problem of the spinning incompressible bead (axisymmetric).

Unknowns on the meridian quarter disk (coordinates ``(r, z)``, R0 = G0 = 1): displacement
``u = (u_r, u_z)`` (P2) and pressure ``p`` (P1), Taylor–Hood on a mesh with quadratic
(isoparametric) geometry. One energy is written,

    E = beta * A_deformed + int W(F) dV0 + int (alpha / 2) R**2 dV0 - int p (det F - 1) dV0,

with ``dV0 = 2 pi r dr dz`` over both hemispheres, ``F`` the cylindrical deformation gradient
(hoop stretch ``1 + u_r / r``), ``R = r + u_r`` and ``A`` the deformed area of revolution of the
curved boundary; its first variation is the residual and the second the Jacobian (UFL
``derivative``). The loads and the law's parameters are Constants, so the forms of a law
compile once for all its parameter values. Newton with chord steps (:mod:`solver.newton`) on a
MUMPS LDL^T factorisation, whose inertia is the stability check and which also gives the load
tangent of the continuation's predictor. Runs unchanged under ``mpirun``. The continuation in
the load is :mod:`solver.fem`.

Importing this module imports DOLFINx; :mod:`solver` imports it lazily.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping

import numpy as np

from solver import newton
from solver._dolfinx import import_dolfinx
from solver.laws import strain_energy
from solver.mesh import TAG_AXIS, TAG_EQUATOR, TAG_SURFACE, quarter_disk
from solver.state import CONTOUR_POINTS, State, reference_angles

dolfinx = import_dolfinx()  # also loads dolfinx.fem.petsc

import basix.ufl  # noqa: E402  (after import_dolfinx, which sets up MPI for the wheel)
import ufl  # noqa: E402
from mpi4py import MPI  # noqa: E402
from petsc4py import PETSc  # noqa: E402

#: Quadrature degree of the volume and surface integrals. The integrands are rational in the
#: reference coordinates (hoop stretch 1/r, quadratic geometry); degree 4 gives d within 1e-9
#: of degree 6 at d ~ 6-8.4 (measured) at half the assembly cost. The boundary volume check is
#: a degree-5 polynomial on each facet, integrated exactly (3-point Gauss).
QUADRATURE_DEGREE = 4

_problem_ids = itertools.count()

#: PETSc options of every problem's linear solver (each under its own prefix, so problems on
#: different meshes or laws never share or overwrite them).
PETSC_OPTIONS: dict[str, str | float | int | bool] = {
    "ksp_type": "preonly",
    # LDL^T of the symmetric (indefinite, saddle-point) Jacobian: its inertia is the stability
    # check (see `BeadProblem.negative_modes`); ICNTL(13) = 1 makes it exact in parallel.
    "pc_type": "cholesky",
    "mat_mumps_icntl_13": 1,
    "pc_factor_mat_solver_type": "mumps",
    "ksp_error_if_not_converged": False,
}

#: Nodes are placed exactly on the axis, the equator and the circle (solver.mesh): only
#: round-off needs absorbing when the boundary facets are located.
_BOUNDARY_TOL = 1e-9


def _create_mesh(comm: MPI.Comm, divisions: tuple[int, int]) -> dolfinx.mesh.Mesh:
    """The quadratic quarter-disk mesh of :mod:`solver.mesh` as a DOLFINx mesh (built on rank 0,
    distributed by DOLFINx), with the facet-cell connectivity the boundary queries need."""
    arrays = quarter_disk(*divisions)
    if comm.rank == 0:
        cells, x = arrays.cells, arrays.x
    else:
        cells, x = np.empty((0, 6), np.int64), np.empty((0, 2), np.float64)
    coord_el = basix.ufl.element("Lagrange", "triangle", 2, shape=(2,), dtype=np.float64)
    msh = dolfinx.mesh.create_mesh(comm, cells, coord_el, x)
    tdim, fdim = 2, 1
    msh.topology.create_connectivity(fdim, tdim)
    msh.topology.create_connectivity(tdim, fdim)
    return msh


def _boundary_facets(msh: dolfinx.mesh.Mesh) -> dict[int, np.ndarray]:
    """Local boundary facets of the axis, the equator and the curved surface, by tag."""
    markers = {
        TAG_AXIS: lambda p: np.abs(p[0]) < _BOUNDARY_TOL,
        TAG_EQUATOR: lambda p: np.abs(p[1]) < _BOUNDARY_TOL,
        TAG_SURFACE: lambda p: np.abs(np.hypot(p[0], p[1]) - 1.0) < _BOUNDARY_TOL,
    }
    return {
        tag: dolfinx.mesh.locate_entities_boundary(msh, 1, marker)
        for tag, marker in markers.items()
    }


def _facet_tags(
    msh: dolfinx.mesh.Mesh, boundary: Mapping[int, np.ndarray]
) -> dolfinx.mesh.MeshTags:
    """``meshtags`` of the boundary facets (sorted, as DOLFINx requires)."""
    facets = np.concatenate(list(boundary.values()))
    values = np.concatenate([np.full(f.size, tag, dtype=np.int32) for tag, f in boundary.items()])
    order = np.argsort(facets)
    return dolfinx.mesh.meshtags(msh, 1, facets[order].astype(np.int32), values[order])


class BeadProblem:
    """The compiled FE problem for one mesh and strain-energy law; reusable across loads.

    Set up top-down as in the DOLFINx demos: the mesh and its boundary tags, the spaces and
    boundary conditions, the energy and its forms (the loads ``alpha``, ``beta`` and the law's
    parameters are Constants, so the forms compile once per law), and the Newton solver with
    its PETSc options (:data:`PETSC_OPTIONS` under a prefix of its own).

    Parameters
    ----------
    divisions : (int, int)
        Core and surface divisions of the quarter-disk mesh (see :mod:`solver.mesh`).
    law : str
        Strain-energy law name (see :mod:`solver.laws`).
    law_params : mapping
        Complete, validated law parameters (changed later by :meth:`set_law_params`).
    comm : MPI communicator, optional
        Defaults to ``MPI.COMM_WORLD``.
    quadrature_degree : int, optional
        Quadrature degree of all integrals (default :data:`QUADRATURE_DEGREE`).
    """

    def __init__(
        self,
        divisions: tuple[int, int],
        law: str,
        law_params: Mapping[str, float],
        *,
        comm=None,
        quadrature_degree: int = QUADRATURE_DEGREE,
    ) -> None:
        self.comm = MPI.COMM_WORLD if comm is None else comm
        self.divisions = (int(divisions[0]), int(divisions[1]))
        self.law = law
        self.law_params = {k: float(v) for k, v in law_params.items()}
        # 1. the mesh and its boundary
        self.mesh = _create_mesh(self.comm, self.divisions)
        boundary = _boundary_facets(self.mesh)
        self.facet_tags = _facet_tags(self.mesh, boundary)
        self._surface_facets = boundary[TAG_SURFACE]
        # 2. spaces, unknowns, loads and boundary conditions
        self._create_spaces()
        self.bcs = self._boundary_conditions(boundary)
        # 3. the energy and its forms (compiled once; the loads are Constants)
        residual, jacobian = self._create_forms(int(quadrature_degree))
        # 4. the Newton solver, its linear solver under its own PETSc options prefix
        self.prefix = f"sdt_bead_{next(_problem_ids)}_"
        self.solver = newton.Newton(
            residual, jacobian, self.w, self.bcs, prefix=self.prefix, ksp_options=PETSC_OPTIONS
        )
        self.last_outcome: newton.NewtonOutcome | None = None
        self.num_dofs = self.W.dofmap.index_map.size_global * self.W.dofmap.index_map_bs
        q_space, _ = self.W.sub(1).collapse()
        self.num_pressure_dofs = q_space.dofmap.index_map.size_global
        self._surface_layout = self._surface_node_layout()
        self.reference_volume = self._assemble("volume")

    # ------------------------------------------------------------------ set-up steps

    def _create_spaces(self) -> None:
        """Taylor–Hood space ``W = P2^2 x P1``, the unknown ``w = (u, p)`` and the loads."""
        cell = self.mesh.basix_cell()
        p2 = basix.ufl.element("Lagrange", cell, 2, shape=(2,))
        p1 = basix.ufl.element("Lagrange", cell, 1)
        self.W = dolfinx.fem.functionspace(self.mesh, basix.ufl.mixed_element([p2, p1]))
        self.V, v_to_w = self.W.sub(0).collapse()
        # Unrolled map (blocked V dof * bs + component -> W dof); a list of one array in 0.11.
        self._v_to_w = np.asarray(v_to_w[0] if isinstance(v_to_w, list) else v_to_w)
        self.w = dolfinx.fem.Function(self.W)
        self.alpha = dolfinx.fem.Constant(self.mesh, PETSc.ScalarType(0.0))
        self.beta = dolfinx.fem.Constant(self.mesh, PETSc.ScalarType(0.0))
        self._law_constants = {
            k: dolfinx.fem.Constant(self.mesh, PETSc.ScalarType(v))
            for k, v in self.law_params.items()
        }

    def _boundary_conditions(
        self, boundary: Mapping[int, np.ndarray]
    ) -> list[dolfinx.fem.DirichletBC]:
        """``u_r = 0`` on the axis and ``u_z = 0`` on the equator (mirror symmetry)."""
        fdim = 1
        u_r, u_z = self.W.sub(0).sub(0), self.W.sub(0).sub(1)
        ur_dofs = dolfinx.fem.locate_dofs_topological(u_r, fdim, boundary[TAG_AXIS])
        uz_dofs = dolfinx.fem.locate_dofs_topological(u_z, fdim, boundary[TAG_EQUATOR])
        zero = PETSc.ScalarType(0.0)
        return [
            dolfinx.fem.dirichletbc(zero, ur_dofs, u_r),
            dolfinx.fem.dirichletbc(zero, uz_dofs, u_z),
        ]

    def _create_forms(self, quadrature_degree: int) -> tuple[dolfinx.fem.Form, dolfinx.fem.Form]:
        """The Lagrangian (written once, see the module docstring), its first and second
        variations and the first's derivative by alpha (compiled), and the compiled forms of
        the energies and the volume check."""
        msh = self.mesh
        md = {"quadrature_degree": quadrature_degree}
        dx = ufl.Measure("dx", domain=msh, metadata=md)
        ds = ufl.Measure("ds", domain=msh, subdomain_data=self.facet_tags, metadata=md)
        u, p = ufl.split(self.w)
        X = ufl.SpatialCoordinate(msh)
        r = X[0]
        g = ufl.grad(u)
        # cylindrical deformation gradient: meridian block, hoop stretch 1 + u_r / r
        F = ufl.as_matrix(
            [
                [1.0 + g[0, 0], g[0, 1], 0.0],
                [g[1, 0], 1.0 + g[1, 1], 0.0],
                [0.0, 0.0, 1.0 + u[0] / r],
            ]
        )
        F2 = ufl.Identity(2) + g
        C = F.T * F
        I1 = ufl.tr(C)
        I2 = 0.5 * (I1**2 - ufl.tr(C * C))
        J = ufl.det(F)
        R = r + u[0]
        # Both hemispheres: factor 2 on the meridian integrals; 2 pi r from the revolution.
        vol = 4.0 * math.pi * r
        n = ufl.FacetNormal(msh)
        t = ufl.as_vector([-n[1], n[0]])
        Ft = F2 * t
        stretch = ufl.sqrt(ufl.dot(Ft, Ft))
        area_density = 4.0 * math.pi * R * stretch
        W_el = strain_energy(self.law, self._law_constants, I1, I2)

        e_el = W_el * vol * dx
        e_cf = 0.5 * self.alpha * R**2 * vol * dx
        e_sf = self.beta * area_density * ds(TAG_SURFACE)
        lagrangian = e_el + e_cf + e_sf - p * (J - 1.0) * vol * dx
        v = ufl.TestFunction(self.W)
        residual = ufl.derivative(lagrangian, self.w, v)
        jacobian = ufl.derivative(residual, self.w, ufl.TrialFunction(self.W))
        # dR/dalpha: the centrifugal term's variation per unit alpha (the predictor's tangent)
        residual_alpha = ufl.derivative(0.5 * R**2 * vol * dx, self.w, v)

        # Volume from the deformed boundary (divergence theorem with G = (0, 2 pi R Z)): an
        # independent check of incompressibility, not the constraint itself.
        Z = X[1] + u[1]
        nz_ds = F2[0, 0] * n[1] - F2[0, 1] * n[0]
        volume = 4.0 * math.pi * R * Z * nz_ds * ds(TAG_SURFACE)

        self._forms = {
            "energy_elastic": dolfinx.fem.form(e_el),
            "energy_centrifugal": dolfinx.fem.form(e_cf),
            "energy_surface": dolfinx.fem.form(e_sf),
            "volume": dolfinx.fem.form(volume),
            "residual_alpha": dolfinx.fem.form(residual_alpha),
        }
        return dolfinx.fem.form(residual), dolfinx.fem.form(jacobian)

    # ------------------------------------------------------------------ solving

    def set_load(self, alpha: float, beta: float) -> None:
        """Set the load constants (no solve)."""
        self.alpha.value = float(alpha)
        self.beta.value = float(beta)

    def set_law_params(self, law_params: Mapping[str, float]) -> None:
        """Set the law's parameters (complete and validated; the same keys as at set-up)."""
        if set(law_params) != set(self._law_constants):
            raise ValueError(
                f"law {self.law!r} takes {sorted(self._law_constants)}, got {sorted(law_params)}"
            )
        for key, value in law_params.items():
            self._law_constants[key].value = float(value)
        self.law_params = {k: float(v) for k, v in law_params.items()}

    def newton(self) -> tuple[bool, str, int]:
        """One Newton solve from the current ``w``; returns ``(converged, reason name, its)``
        (``its``: Newton and chord steps; :attr:`last_outcome` also counts the
        factorisations)."""
        out = self.solver.solve()
        self.last_outcome = out
        finite = bool(np.all(np.isfinite(self.w.x.array)))
        finite = self.comm.allreduce(finite, op=MPI.LAND)
        return out.converged and finite, out.reason, out.iterations

    def tangent(self) -> np.ndarray:
        """``dw/dalpha`` at the current solution (local dof values), from the last
        factorisation: one back-substitution."""
        return self.solver.tangent(self._forms["residual_alpha"])

    def negative_modes(self) -> int:
        """Unstable directions of the last factorised Jacobian.

        The Jacobian of the Lagrangian is a saddle-point matrix: at a stable equilibrium its
        LDL^T factorisation has exactly one negative pivot per pressure DOF (Sylvester's law of
        inertia on the constrained Hessian). Every extra negative pivot is a direction that
        lowers the energy at fixed volume; on coarse meshes at large beta * alpha these are the
        spurious element-scale boundary oscillations.
        """
        return self.solver.inertia_negative() - self.num_pressure_dofs

    # ------------------------------------------------------------------ outputs

    def _assemble(self, name: str) -> float:
        local = dolfinx.fem.assemble_scalar(self._forms[name])
        return float(self.comm.allreduce(local, op=MPI.SUM))

    def _surface_node_layout(self) -> np.ndarray:
        """Per owned surface facet: geometry nodes and V dofs (pole end, middle, equator end)."""
        msh = self.mesh
        n_owned = msh.topology.index_map(1).size_local
        f2c = msh.topology.connectivity(1, 2)
        c2f = msh.topology.connectivity(2, 1)
        gdofs = msh.geometry.dofmaps[0]
        rows = []
        for f in self._surface_facets:
            if f >= n_owned:
                continue
            cell = f2c.links(f)[0]
            local = int(np.flatnonzero(c2f.links(cell) == f)[0])
            verts = [i for i in range(3) if i != local]
            nodes = [verts[0], 3 + local, verts[1]]
            geo = gdofs[cell][nodes]
            vd = self.V.dofmap.cell_dofs(cell)[nodes]
            xg = msh.geometry.x[geo, :2]
            if np.arctan2(xg[0, 0], xg[0, 1]) > np.arctan2(xg[2, 0], xg[2, 1]):
                geo, vd = geo[::-1], vd[::-1]
            rows.append(np.concatenate([geo, vd]))
        return np.array(rows, dtype=np.int64).reshape(-1, 6)

    def surface_facets(self) -> tuple[np.ndarray, np.ndarray]:
        """Reference and displacement nodes of all surface facets, ordered pole to equator.

        Returns
        -------
        x_ref, u : ndarray, shape (n_facets, 3, 2)
            ``(r, z)`` of the three quadratic nodes (pole end, middle, equator end) and their
            displacements, gathered on every rank.
        """
        lay = self._surface_layout
        xg = self.mesh.geometry.x[lay[:, :3], :2]
        uv = np.empty((lay.shape[0], 3, 2))
        ua = self.w.x.array[self._v_to_w]
        bs = self.V.dofmap.index_map_bs
        for comp in range(2):
            uv[:, :, comp] = ua[lay[:, 3:] * bs + comp]
        xg_all = np.concatenate(self.comm.allgather(xg)).reshape(-1, 3, 2)
        uv_all = np.concatenate(self.comm.allgather(uv)).reshape(-1, 3, 2)
        theta_mid = np.arctan2(xg_all[:, 1, 0], xg_all[:, 1, 1])
        order = np.argsort(theta_mid)
        return xg_all[order], uv_all[order]

    def contour(self, theta: np.ndarray) -> np.ndarray:
        """Deformed boundary points ``(r, z)`` of the material points at reference polar angles
        ``theta`` (from the pole), evaluated on the quadratic facets."""
        xr, uv = self.surface_facets()
        return _eval_facets(xr, uv, np.asarray(theta, dtype=float))

    def state(self, alpha: float, beta: float, its: int, mesh: str) -> State:
        """The :class:`State` of the current solution."""
        theta = reference_angles(CONTOUR_POINTS)
        contour = self.contour(theta)
        d_max = 2.0 * float(np.max(contour[:, 1]))
        d_min = 2.0 * float(np.max(contour[:, 0]))
        return State(
            alpha=float(alpha),
            beta=float(beta),
            aspect_ratio=d_max / d_min,
            d_max=d_max,
            d_min=d_min,
            contour_rz=contour,
            volume=self._assemble("volume"),
            energy_surface=self._assemble("energy_surface"),
            energy_elastic=self._assemble("energy_elastic"),
            energy_centrifugal=self._assemble("energy_centrifugal"),
            newton_iterations=int(its),
            negative_modes=self.negative_modes(),
            law=self.law,
            mesh=mesh,
            law_params=dict(self.law_params),
        )


def _eval_facets(xr: np.ndarray, uv: np.ndarray, theta: np.ndarray) -> np.ndarray:
    th_a = np.arctan2(xr[:, 0, 0], xr[:, 0, 1])
    th_b = np.arctan2(xr[:, 2, 0], xr[:, 2, 1])
    k = np.clip(np.searchsorted(th_b, theta, side="left"), 0, len(th_b) - 1)
    span = th_b[k] - th_a[k]
    s = np.clip((theta - th_a[k]) / span, 0.0, 1.0)

    def shape(s):
        return np.stack([(1 - s) * (1 - 2 * s), 4 * s * (1 - s), s * (2 * s - 1)], axis=-1)

    # The quadratic arc's polar angle is nearly linear in s; a few fixed-point corrections
    # make the material point sit at exactly the requested reference angle.
    for _ in range(3):
        xs = np.einsum("nk,nkc->nc", shape(s), xr[k])
        s = np.clip(s + (theta - np.arctan2(xs[:, 0], xs[:, 1])) / span, 0.0, 1.0)
    return np.einsum("nk,nkc->nc", shape(s), xr[k] + uv[k])
