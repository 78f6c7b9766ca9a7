"""Many systems of the same shape at once: vectorised G, J, K and the dimensions of the decomposition.

A parameter sweep moves a contact, changes a joint's stiffness or the load, and
asks for the same few numbers at every point (``h``, ``e``, ``p``, the
properties of Definition 1, ``t_p``, the singular values of G).  Building a
:class:`~grasp_explorer.engine.system.System` and calling :func:`decompose` per point
spends most of its time on validation and on dozens of tiny LAPACK calls; here
the geometry of one validated base system is re-evaluated for a whole batch
(``B`` points) and every factorisation is one stacked call:

- :func:`batch_matrices`: ``G`` (eq. 4, 9), ``J`` (eq. 6, 9) and the compliance
  ``C = C_s + J C_q J^T`` (eq. 11) for ``B`` contact placements, joint
  stiffnesses and loads, in the base system's layout;
- :func:`decompose_batch`: ``rank G``, ``h = dim ker G``, ``rank J``,
  ``e = rank A^T J`` (eq. 25: ``E = A H^-1 R(A^T J)``), ``p = h - e`` (eq. 27),
  ``t_p = -G_K^R w`` (Proposition 1) and the singular values of G, with the
  same rank decisions as :func:`~grasp_explorer.engine.decomposition.decompose`
  (relative ``rtol``, Frobenius norms of the producing matrices, ``J``
  column-equilibrated).

Systems whose ranks differ are grouped by rank, so a batch may mix them.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np

from .errors import PhysicsError
from .linalg import DEFAULT_RTOL, definiteness, equilibrate_columns, equilibrated_cholesky
from .contacts import PLANAR_ROWS, contact_directions, planar_keep, transmits_torsion
from .system import System, compliance_matrix


def _skew(v: np.ndarray) -> np.ndarray:
    """Stacked cross-product matrices: ``(..., 3) -> (..., 3, 3)``."""
    out = np.zeros(v.shape[:-1] + (3, 3))
    x, y, z = v[..., 0], v[..., 1], v[..., 2]
    out[..., 0, 1], out[..., 0, 2] = -z, y
    out[..., 1, 0], out[..., 1, 2] = z, -x
    out[..., 2, 0], out[..., 2, 1] = -y, x
    return out


@dataclass
class BatchMatrices:
    """``G`` (B, d, t), ``J`` (B, t, q), compliance ``C`` (B, t, t), wrench ``w`` (B, d); and the parts
    of ``C = C_s + J C_q J^T``: ``C_s`` (t, t, shared) and the diagonal of ``C_q`` (B, q)."""

    G: np.ndarray
    J: np.ndarray
    C: np.ndarray
    w: np.ndarray
    Cs: Optional[np.ndarray] = None
    Cq_diag: Optional[np.ndarray] = None


def batch_matrices(system: System, positions: Optional[np.ndarray] = None, normals: Optional[np.ndarray] = None,
                   stiffness: Optional[np.ndarray] = None, wrench: Optional[np.ndarray] = None,
                   batch: Optional[int] = None) -> BatchMatrices:
    """G, J and C of ``B`` variants of a geometric ``system``.

    ``positions`` and ``normals`` (B, n_contacts, 3; unit inward normals) replace
    the contacts' placements, ``stiffness`` (B, q) the joints' k_p and ``wrench``
    (B, d) the load; any of them may be None (the base system's).  The contacts'
    models, links and compliances, and the joints' axes and origins, are the base
    system's.  Entries are in the base system's layout (``system.layout``).  The
    matrices are Bicchi's ``G`` (eq. 4, 9), ``J`` (eq. 6, 9) and ``C = C_s + J C_q J^T`` (eq. 11).

    >>> from grasp_explorer import load_model
    >>> s = load_model("models/bicchi_7_1_simple_gripper.json")
    >>> mats = batch_matrices(s, stiffness=np.array([[100.0], [200.0]]))
    >>> mats.G.shape, mats.J.shape, mats.C.shape, bool(np.allclose(mats.G[0], s.G))
    ((2, 6, 12), (2, 12, 1), (2, 12, 12), True)
    """
    geo = system.geometry
    if geo is None or system.model is None:
        raise ValueError("batch_matrices needs a model with geometry (contacts and joints), not raw matrices")
    sizes = [a.shape[0] for a in (positions, normals, stiffness, wrench) if a is not None]
    B = batch if batch is not None else (sizes[0] if sizes else 1)
    if any(s != B for s in sizes):
        raise ValueError(f"batch sizes differ: {sizes}")
    n = len(geo.contact_models)
    q = len(geo.joint_types)
    P = np.broadcast_to(geo.contact_positions, (B, n, 3)) if positions is None else np.asarray(positions, float)
    N = np.broadcast_to(geo.contact_normals, (B, n, 3)) if normals is None else np.asarray(normals, float)
    Z, O = geo.joint_axes, geo.joint_origins
    force_cols, torque_cols, force_rows, torque_rows = [], [], [], []
    for i, model in enumerate(geo.contact_models):
        p, nrm = P[:, i], N[:, i]
        # Contact displacement (lin) and link rotation (ang) per joint on the contact's path (eq. 6).
        lin = np.zeros((B, 3, q))
        ang = np.zeros((B, 3, q))
        for j in geo.contact_joints[i]:
            if geo.joint_types[j] == "revolute":
                lin[:, :, j] = np.cross(Z[j], p - O[j])
                ang[:, :, j] = Z[j]
            else:
                lin[:, :, j] = Z[j]
        fd, td = contact_directions(model, nrm)  # (B, k, 3): the rows of H (eq. 9)
        # Columns (d, c x d) of G for each force direction d (rows of fd), eq. (4).
        top = np.swapaxes(fd, 1, 2)
        bottom = _skew(p) @ top
        force_cols.append(np.concatenate([top, bottom], axis=1))
        force_rows.append(fd @ lin)
        if transmits_torsion(model):
            torque_cols.append(np.concatenate([np.zeros((B, 3, td.shape[1])), np.swapaxes(td, 1, 2)], axis=1))
            torque_rows.append(td @ ang)
    G = np.concatenate(force_cols + torque_cols, axis=2)
    J = np.concatenate(force_rows + torque_rows, axis=1)
    if geo.actuation is not None:  # mimic joints: J = J_all A (the servoed joints' columns)
        J = J @ geo.actuation
        q = geo.actuation.shape[1]
    if system.model.planar:
        keep = planar_keep(geo.contact_models)
        G = G[:, PLANAR_ROWS][:, :, keep]
        J = J[:, keep]
    if G.shape[1:] != system.G.shape or J.shape[1:] != system.J.shape:  # pragma: no cover - a layout bug
        raise AssertionError("batch layout differs from the base system's")
    if stiffness is None:
        Cq = np.broadcast_to(system.Cq, (B, q, q))
    else:
        k = np.asarray(stiffness, float)
        if k.shape != (B, q) or not np.all(np.isfinite(k)) or np.any(k <= 0):
            raise ValueError("joint stiffnesses must be positive finite numbers, one per joint")
        Cq = np.zeros((B, q, q))
        Cq[:, np.arange(q), np.arange(q)] = 1.0 / k
    C = compliance_matrix(system.Cs[None], J, Cq)
    w = np.broadcast_to(system.wrench, (B, system.G.shape[0])) if wrench is None else np.asarray(wrench, float)
    return BatchMatrices(G=G, J=J, C=C, w=np.array(w, dtype=float), Cs=system.Cs,
                         Cq_diag=np.array(np.diagonal(Cq, axis1=1, axis2=2)))


def _batch_stiffness(mats: BatchMatrices) -> np.ndarray:
    """``K = C^-1`` (B, t, t) for systems whose ``C_s`` is not positive definite (else the load share
    is solved from ``C_s`` and ``C_q`` directly, see :func:`decompose_batch`), with the same
    positive-definiteness test as the one-at-a-time path (Bicchi eq. 11)."""
    C = mats.C
    for i in range(C.shape[0]):  # the one-at-a-time test (equilibrated Cholesky): independent of row units
        if equilibrated_cholesky(0.5 * (C[i] + C[i].T)) is None:  # definiteness()'s verdict, without eigenvalues
            check = definiteness(C[i])  # the eigenvalues, for the message only
            raise PhysicsError(f"batch[{i}]", "the compliance C_s + J C_q J^T is "
                               f"{'singular' if check.verdict == 'singular' else 'not positive definite'} "
                               f"({check.describe()}), so the stiffness K does not exist")
    K = np.linalg.inv(C)
    return 0.5 * (K + np.swapaxes(K, 1, 2))


def _stacked_solve_equilibrated(m: np.ndarray, rhs: np.ndarray, refine: int = 2) -> np.ndarray:
    """:func:`~grasp_explorer.engine.linalg.solve_equilibrated` for a stack ``m`` (b, n, n), ``rhs`` (b, n, k)."""
    d = 1.0 / np.sqrt(np.abs(m).max(axis=2))
    ms = d[:, :, None] * m * d[:, None, :]
    x = d[:, :, None] * np.linalg.solve(ms, d[:, :, None] * rhs)
    for _ in range(refine):
        x = x + d[:, :, None] * np.linalg.solve(ms, d[:, :, None] * (rhs - m @ x))
    return x


@dataclass
class BatchDecomposition:
    """The dimensions and load share of ``B`` decompositions (see the module docstring)."""

    rank_G: np.ndarray  # (B,)
    rank_J: np.ndarray
    h: np.ndarray
    e: np.ndarray
    p: np.ndarray
    t_p: np.ndarray  # (B, t)
    sigma_G: np.ndarray  # (B, min(d, t)) singular values of G, descending
    d: int
    t: int
    q: int

    def properties(self) -> dict[str, np.ndarray]:
        """Definition 1 (Prattichizzo & Bicchi 1996), as boolean arrays."""
        return {
            "defective": self.rank_J < self.t,
            "indeterminate": self.rank_G < self.d,
            "redundant": self.rank_J < self.q,
            "graspable": self.h > 0,
            "hyperstatic": self.p > 0,
        }


def _stacked_rank(m: np.ndarray, scale: np.ndarray, rtol: float) -> np.ndarray:
    """Numerical rank of each matrix in ``m`` (B, r, c) against ``rtol * scale`` (B,)."""
    if m.shape[1] == 0 or m.shape[2] == 0:
        return np.zeros(m.shape[0], dtype=int)
    s = np.linalg.svd(m, compute_uv=False)
    return np.count_nonzero(s > (rtol * scale)[:, None], axis=1)


def decompose_batch(mats: BatchMatrices, rtol: float = DEFAULT_RTOL) -> BatchDecomposition:
    """``rank G``, ``h``, ``rank J``, ``e``, ``p``, ``t_p`` and the singular values of G for each system.

    Raises :class:`PhysicsError` (field ``"batch[i]"``) when the compliance of system ``i`` is singular
    or not positive definite, as :func:`~grasp_explorer.engine.system.structural_stiffness` would (never
    for positive contact compliances and joint stiffnesses: ``C_s`` is then positive definite).  The
    dimensions are those of Bicchi eq. (2) (``h``), (25) (``e``) and (27) (``p``), ``t_p`` that of
    Proposition 1.

    >>> from grasp_explorer import load_model
    >>> bd = decompose_batch(batch_matrices(load_model("models/bicchi_7_1_simple_gripper.json"), batch=2))
    >>> bd.h.tolist(), bd.e.tolist(), bd.p.tolist(), bd.t_p.shape
    ([6, 6], [1, 1], [5, 5], (2, 12))
    """
    G, J, w = mats.G, mats.J, mats.w
    B, d, t = G.shape
    q = J.shape[2]
    # The load share from C_s and C_q (as decompose does, without forming K) when C_s is positive definite.
    parts = (mats.Cs is not None and mats.Cq_diag is not None and t > 0
             and equilibrated_cholesky(mats.Cs) is not None)
    K = None if parts else _batch_stiffness(mats) if t else np.zeros((B, 0, 0))
    # G = U S V^T: rank against rtol ||G||_F (the scale of grasp_matrix_right_inverse).
    u, s, vt = np.linalg.svd(G, full_matrices=True)
    normG = np.sqrt((G * G).sum(axis=(1, 2)))
    rank_G = np.count_nonzero(s > (rtol * normG)[:, None], axis=1)
    # J column-equilibrated (columns at or below rtol ||J||_F are zero), as decompose does.
    if q:
        Js, normJ, _ = equilibrate_columns(J, rtol)
        rank_J = _stacked_rank(Js, normJ, rtol)
    else:
        Js, normJ, rank_J = J, np.zeros(B), np.zeros(B, dtype=int)
    h = t - rank_G
    e = np.zeros(B, dtype=int)
    t_p = np.zeros((B, t))
    for r in np.unique(rank_G):
        idx = np.flatnonzero(rank_G == r)
        vr = np.swapaxes(vt[idx, :r, :], 1, 2)  # (b, t, r)
        rhs = np.swapaxes(u[idx, :, :r] / s[idx, None, :r], 1, 2) @ w[idx][:, :, None]  # (b, r, 1)
        if r and parts:
            # The equilibrium of the contact springs and the servos (grasp_matrix_right_inverse).
            b = idx.size
            JL = J[idx] * np.sqrt(np.maximum(mats.Cq_diag[idx], 0.0))[:, None, :]
            n = t + q + r
            M = np.zeros((b, n, n))
            M[:, :t, :t] = mats.Cs
            M[:, :t, t:t + q] = JL
            M[:, t:t + q, :t] = np.swapaxes(JL, 1, 2)
            M[:, t:t + q, t:t + q] = -np.eye(q)
            M[:, :t, t + q:] = vr
            M[:, t + q:, :t] = np.swapaxes(vr, 1, 2)
            R = np.zeros((b, n, 1))
            R[:, t + q:] = rhs
            t_p[idx] = -_stacked_solve_equilibrated(M, R)[:, :t, 0]
        elif r:
            # G_K^R = K V_r (V_r^T K V_r)^-1 S_r^-1 U_r^T (Proposition 1, on range G).
            kv = K[idx] @ vr
            t_p[idx] = -(kv @ np.linalg.solve(np.swapaxes(vr, 1, 2) @ kv, rhs))[:, :, 0]
        # A: the rows of V^T beyond the rank, an orthonormal basis of ker G; e = rank A^T J (eq. 25).
        if t - r and q:
            L = vt[idx, r:, :] @ Js[idx]  # (b, h, q)
            e[idx] = _stacked_rank(L, normJ[idx], rtol)
    return BatchDecomposition(rank_G=rank_G, rank_J=rank_J, h=h, e=e, p=h - e, t_p=t_p, sigma_G=s,
                              d=d, t=t, q=q)
