"""Seeded random manipulation systems, for tests, benchmarks and sweeps.

``random_model(seed, n_contacts, n_joints)`` returns a model dict (the public
format) with several serial chains rooted at the ground or at fixed links (a
palm, a chest), contacts on fixed links and on any link of any chain, a mix of
contact models, revolute and prismatic joints, and (with ``redundant``) extra
joints that only add self-motion.  Geometry is generic: positions on a sphere
of radius ``length`` around the origin, normals pointing roughly to its centre.
"""

from __future__ import annotations

from typing import Optional, Sequence

import numpy as np

from .contacts import CONTACT_MODELS


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v)


def random_model(
    seed: int,
    n_contacts: int = 4,
    n_joints: int = 6,
    *,
    models: Optional[Sequence[str]] = None,
    n_chains: Optional[int] = None,
    n_fixed_links: int = 1,
    prismatic_fraction: float = 0.2,
    fixed_contact_fraction: float = 0.2,
    redundant: bool = False,
    length: float = 100.0,
) -> dict:
    """A random model dict: ``n_contacts`` contacts, ``n_joints`` joints (see module docstring)."""
    rng = np.random.default_rng(seed)
    models = list(models or CONTACT_MODELS)
    fixed = [f"fixed{k}" for k in range(n_fixed_links)]
    roots = ["ground"] + fixed
    n_chains = n_chains or max(1, min(n_joints, int(rng.integers(1, 5))))
    joints, chain_links = [], [[] for _ in range(n_chains)]
    for j in range(n_joints):
        ch = j % n_chains
        parent = chain_links[ch][-1] if chain_links[ch] else roots[int(rng.integers(len(roots)))]
        child = f"ch{ch}_l{len(chain_links[ch])}"
        chain_links[ch].append(child)
        prismatic = rng.random() < prismatic_fraction
        joints.append({
            "name": f"j{j}", "type": "prismatic" if prismatic else "revolute",
            "axis": _unit(rng.normal(size=3)).tolist(),
            "origin": (rng.normal(size=3) * length * 1.5).tolist(),
            "parent": parent, "child": child,
            "stiffness": float(10 ** rng.uniform(1, 3) * (1.0 if prismatic else length)),
        })
    if redundant and n_joints:
        # Extra joints beyond the last contact of a chain add self-motion only.
        for ch in range(min(2, n_chains)):
            if chain_links[ch]:
                j = len(joints)
                joints.append({
                    "name": f"j{j}", "type": "revolute", "axis": _unit(rng.normal(size=3)).tolist(),
                    "origin": (rng.normal(size=3) * length).tolist(), "parent": chain_links[ch][-1],
                    "child": f"ch{ch}_tip", "stiffness": float(10 ** rng.uniform(1, 3) * length),
                })
    movable = [l for links in chain_links for l in links]
    contacts = []
    for i in range(n_contacts):
        if not movable or rng.random() < fixed_contact_fraction:
            link = roots[int(rng.integers(len(roots)))]
        else:
            link = movable[int(rng.integers(len(movable)))]
        p = _unit(rng.normal(size=3)) * length
        n = _unit(-p / length + 0.3 * rng.normal(size=3))
        model = models[int(rng.integers(len(models)))]
        contacts.append({
            "name": f"c{i}", "link": link, "position": p.tolist(), "normal": n.tolist(), "model": model,
            "compliance": {"force": float(10 ** rng.uniform(-2, -1)), "torque": float(10 ** rng.uniform(-3, -1) / length)},
            "friction": float(rng.uniform(0.3, 1.0)),
        })
    wrench = np.concatenate([rng.normal(size=3), rng.normal(size=3) * length]).tolist()
    return {
        "name": f"random-{seed}", "links": [{"name": f, "fixed": True} for f in fixed],
        "joints": joints, "contacts": contacts, "load": {"wrench": wrench},
    }
