"""Seeded random URDF robots, as model documents with an inline ``robot.urdf_xml`` (the style of
``engine/random_systems.py``).

:func:`random_robot` grows a tree: each new link hangs from a random earlier one by a revolute,
continuous, prismatic or fixed joint (and now and then a mimic joint following an earlier servoed one),
with a random origin (``xyz`` within 0.12 m, random ``rpy``) and a random axis; the configuration is
random within the limits, the base at a random pose, fixed or (``floating``) free.  Contacts, with
mixed contact models, lie on a sphere of radius ``radius`` mm about the origin with normals roughly
towards its centre, on random links (a contact is rigidly attached to its link wherever it is).
"""

from __future__ import annotations

from typing import Optional

import numpy as np

CONTACT_MODELS = ("hard_finger", "soft_finger", "frictionless", "complete")


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v)


def _fmt(values) -> str:
    return " ".join(repr(float(x)) for x in values)


def random_robot(seed: int, n_links: int = 6, n_contacts: int = 4, *, floating: bool = False,
                 mimic_fraction: float = 0.15, fixed_fraction: float = 0.2, prismatic_fraction: float = 0.15,
                 models: Optional[tuple[str, ...]] = None, radius: float = 80.0) -> dict:
    """A random robot model document (see the module docstring); lengths in mm."""
    rng = np.random.default_rng(seed)
    models = models or CONTACT_MODELS
    links = ["root"]
    joints_xml, configuration, servoed = [], {}, []
    for k in range(1, n_links):
        parent = links[int(rng.integers(len(links)))]
        child = f"link{k}"
        name = f"joint{k}"
        xyz = rng.uniform(-0.12, 0.12, size=3)
        rpy = rng.uniform(-np.pi, np.pi, size=3)
        axis = _unit(rng.normal(size=3))
        u = rng.random()
        extra = ""
        if u < fixed_fraction:
            kind = "fixed"
        elif u < fixed_fraction + prismatic_fraction:
            kind = "prismatic"
        elif servoed and u < fixed_fraction + prismatic_fraction + mimic_fraction:
            kind = "prismatic" if rng.random() < 0.3 else "revolute"
            source = servoed[int(rng.integers(len(servoed)))]
            multiplier, offset = float(rng.uniform(-1.5, 1.5)), float(rng.uniform(-0.2, 0.2))
            extra = f'<mimic joint="{source}" multiplier="{multiplier!r}" offset="{offset!r}"/>'
        else:
            kind = "continuous" if rng.random() < 0.3 else "revolute"
        limit = ""
        if kind in ("revolute", "prismatic"):
            lo, hi = (-0.05, 0.05) if kind == "prismatic" else sorted(rng.uniform(-2.5, 2.5, size=2))
            limit = f'<limit lower="{float(lo)!r}" upper="{float(hi)!r}" effort="1" velocity="1"/>'
            if not extra:
                configuration[name] = float(rng.uniform(lo, hi))
        elif kind == "continuous":
            configuration[name] = float(rng.uniform(-np.pi, np.pi))
        if kind != "fixed" and not extra:
            servoed.append(name)
        joints_xml.append(
            f'<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>'
            f'<origin xyz="{_fmt(xyz)}" rpy="{_fmt(rpy)}"/>' + (f'<axis xyz="{_fmt(axis)}"/>' if kind != "fixed" else "")
            + limit + extra + "</joint>")
        links.append(child)
    xml = (f'<robot name="random{seed}">' + "".join(f'<link name="{l}"/>' for l in links) + "".join(joints_xml)
           + "</robot>")
    contacts = []
    for i in range(n_contacts):
        p = _unit(rng.normal(size=3)) * radius
        n = _unit(-p / radius + 0.3 * rng.normal(size=3))
        contacts.append({
            "name": f"c{i}", "link": links[int(rng.integers(len(links)))], "position": p.tolist(), "normal": n.tolist(),
            "model": models[int(rng.integers(len(models)))],
            "compliance": {"force": float(10 ** rng.uniform(-2, -1)), "torque": float(10 ** rng.uniform(-3, -1) / radius)},
            "friction": float(rng.uniform(0.3, 1.0)),
        })
    base = {"position": (rng.normal(size=3) * 20).tolist(), "wxyz": _unit(rng.normal(size=4)).tolist()}
    if floating:
        base.update(floating=True, stiffness={"translation": float(10 ** rng.uniform(1, 3)),
                                              "rotation": float(10 ** rng.uniform(3, 5))})
    return {
        "version": 1, "name": f"random robot {seed}", "units": {"length": "mm", "force": "N"},
        "robot": {"urdf_xml": xml, "base": base, "configuration": configuration,
                  "stiffness": {"default": float(10 ** rng.uniform(3, 5))}},
        "contacts": contacts,
        "load": {"wrench": np.concatenate([rng.normal(size=3), rng.normal(size=3) * radius]).tolist()},
    }
