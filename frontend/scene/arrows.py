"""The arrow rule, as pure numpy: where the arrow of a force on the object at a contact is drawn.

A push (into the object) ends at the contact and a pull (out of it) starts there, so that the arrow stays
outside the object; either stops just outside the contact's friction cone (or its sphere) and clear of a
fixed link's block, so that the direction reads.  An arrow along the contact's own link is moved beside
the link, on the side the link leans away from; the load share t_p (Bicchi 1993 eq. 31's first term) is
drawn beside t.  :func:`force_arrows` draws many at once without a Python loop (an animation draws them
every frame); :func:`force_arrow` is the same rule for one arrow (tests/test_scene_frames.py checks the
batch against a contact-by-contact reference).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional, Sequence

import numpy as np

from ..geometry import perpendicular
from .style import SceneStyle


@dataclass(frozen=True)
class ArrowRule:
    """Per contact, what the rule needs of a drawing, as arrays (prepared once per drawing)."""

    has_mu: np.ndarray  # (n,) bool: the contact has a friction cone
    mu_cos: np.ndarray  # (n,) the cosine of the cone's half angle (inf: no cone)
    has_box: np.ndarray  # (n,) bool: a fixed link's block is behind the contact
    any_box: bool
    box: np.ndarray  # (n, 3) the block's centre from the contact (display units)
    box2: np.ndarray  # (n,) |box|²
    dirs: Optional[np.ndarray]  # (n, k, 3) unit directions along the link bodies that end there, padded
    has_dir: np.ndarray  # (n, k) bool: which of ``dirs`` are real
    view_dir: np.ndarray  # (3,) towards the camera
    view_cross: np.ndarray  # (3, 3): a @ view_cross = a × v, v = view_dir
    sphere_r: float
    cone_h: float
    style: SceneStyle


def arrow_rule(friction: Sequence[Optional[float]], contact_box: Sequence[Optional[np.ndarray]],
               link_dirs: Sequence[np.ndarray], view_dir: np.ndarray, style: SceneStyle) -> ArrowRule:
    """The rule's arrays for contacts of friction coefficients ``friction`` (None: no cone), fixed blocks
    ``contact_box`` (their centres from the contacts, or None), link directions ``link_dirs`` and the
    direction ``view_dir`` towards the camera."""
    n = len(friction)
    has_box = np.array([b is not None for b in contact_box], bool)
    kmax = max((len(d) for d in link_dirs), default=0)
    dirs = np.zeros((n, kmax, 3))
    has_dir = np.zeros((n, kmax), bool)
    for i, d in enumerate(link_dirs):
        dirs[i, :len(d)] = d
        has_dir[i, :len(d)] = True
    box = np.array([b if b is not None else np.zeros(3) for b in contact_box], float).reshape(n, 3)
    v = view_dir
    return ArrowRule(has_mu=np.array([m is not None for m in friction], bool),
                     mu_cos=np.array([np.cos(np.arctan(m)) if m is not None else np.inf for m in friction], float),
                     has_box=has_box, any_box=bool(has_box.any()), box=box, box2=np.einsum("ij,ij->i", box, box),
                     dirs=dirs if kmax else None, has_dir=has_dir, view_dir=np.asarray(v, float),
                     view_cross=np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]]),
                     sphere_r=style.sphere_radius, cone_h=style.cone_height, style=style)


def _beside_links(rule: ArrowRule, idx: np.ndarray, every: bool, body: np.ndarray, side: np.ndarray
                  ) -> tuple[np.ndarray, Optional[np.ndarray]]:
    """The side each arrow is moved to and the shift (None: none) that moves an arrow hidden by its own
    link (within ``link_along_cos`` of the link's direction) beside it, on the side the link leans away from."""
    if rule.dirs is None:
        return side, None
    dirs = rule.dirs if every else rule.dirs[idx]  # (m, k, 3), padded
    along = np.where(rule.has_dir if every else rule.has_dir[idx], np.einsum("mkj,mj->mk", dirs, body), -np.inf)
    j = np.argmax(along >= along.max(axis=1, keepdims=True) - 1e-9, axis=1)  # the first of tied directions
    rows = np.arange(len(idx))
    top = along[rows, j]
    hides = top > rule.style.link_along_cos
    if not hides.any():
        return side, None
    lean = np.einsum("ij,ij->i", dirs[rows, j] - np.where(hides, top, 0.0)[:, None] * body, side)
    side = np.where((hides & (lean > 0))[:, None], -side, side)
    return side, np.where(hides[:, None], rule.style.link_clear * side, 0.0)


def _standoff(rule: ArrowRule, idx: np.ndarray, every: bool, body: np.ndarray, n: np.ndarray) -> np.ndarray:
    """How far from its contact each arrow starts: outside the friction cone (or the sphere), clear of a
    fixed link's block (its bounding sphere, along the arrow's body)."""
    st = rule.style
    cos = -np.einsum("ij,ij->i", body, n)
    cone = (rule.has_mu if every else rule.has_mu[idx]) & (cos >= (rule.mu_cos if every else rule.mu_cos[idx]))
    stand = np.where(cone, np.minimum(st.standoff_cone * rule.cone_h / np.maximum(cos, st.standoff_cos),
                                      st.standoff_cones * rule.cone_h), st.standoff_sphere * rule.sphere_r)
    if rule.any_box:
        box = rule.box if every else rule.box[idx]
        b = np.einsum("ij,ij->i", box, body)
        disc = b * b - (rule.box2 if every else rule.box2[idx]) + 0.75 * st.fixed_box ** 2
        root = np.sqrt(np.maximum(disc, 0.0))
        clear = (rule.has_box if every else rule.has_box[idx]) & (disc > 0) & (b + root > 0)
        stand = np.where(clear, np.maximum(stand, b + root + st.standoff_box), stand)
    return stand


def force_arrows(rule: ArrowRule, normals: np.ndarray, idx: np.ndarray, p: np.ndarray, fh: np.ndarray,
                 length: np.ndarray, beside: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The arrows of forces on the object at contacts ``idx`` (m,) whose normals are rows of ``normals``
    (every contact's, as posed), drawn at ``p`` (m, 3), unit directions ``fh`` (m, 3), ``length`` (m,)
    long; ``beside``: moved beside t (t_p).  Returns ``(tails, tips, outer ends)``, each (m, 3)."""
    every = len(idx) == len(rule.has_mu)  # all contacts, in order: no gathering
    n = normals if every else normals[idx]
    push = np.einsum("ij,ij->i", fh, n) >= 0.0
    body = fh * np.where(push, -1.0, 1.0)[:, None]  # from the contact along the arrow
    side = body @ rule.view_cross  # body × the view direction
    size = np.sqrt(np.einsum("ij,ij->i", side, side))
    ok = size > 1e-6
    side /= np.where(ok, size, 1.0)[:, None]
    if not ok.all():
        for m in np.flatnonzero(~ok).tolist():
            side[m] = perpendicular(body[m])
    side, shift = _beside_links(rule, idx, every, body, side)
    if beside:  # t_p beside t: the two tell apart when they coincide
        step = rule.style.beside_shift * side
        shift = step if shift is None else shift + step
    near = p + _standoff(rule, idx, every, body, n)[:, None] * body
    if shift is not None:
        near += shift
    far = near + length[:, None] * body
    pushed = push[:, None]
    return np.where(pushed, far, near), np.where(pushed, near, far), far


def force_arrow(rule: ArrowRule, normals: np.ndarray, i: int, p: np.ndarray, fh: np.ndarray, length: float,
                beside: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`force_arrows` for one arrow, of a force along ``fh`` at contact ``i`` drawn at ``p``:
    ``(tail, tip, outer end)``."""
    tails, tips, outers = force_arrows(rule, normals, np.array([i]), np.asarray(p, float)[None],
                                       np.asarray(fh, float)[None], np.array([float(length)]), beside)
    return tails[0], tips[0], outers[0]
