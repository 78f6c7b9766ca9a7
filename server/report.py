"""Plain-text report of a decomposition (what ``grasp-explorer analyze`` prints)."""

from __future__ import annotations

import numpy as np

from .engine import Decomposition, Response


def _fmt(x: float) -> str:
    return f"{x: .4g}" if abs(x) >= 1e-12 else "  0"


def _table(layout, columns: list[tuple[str, np.ndarray]]) -> list[str]:
    head = f"  {'contact':<12}{'comp':<6}" + "".join(f"{name:>11}" for name, _ in columns)
    lines = [head]
    for i, entry in enumerate(layout):
        row = f"  {entry['contact']:<12}{entry['component']:<6}"
        row += "".join(f"{_fmt(col[i]):>11}" for _, col in columns)
        lines.append(row)
    return lines


def decomposition_report(dec: Decomposition) -> str:
    """A readable report: dims, properties, load share, E and P with their layout labels, warnings."""
    system = dec.system
    d = dec.dims
    props = dec.properties
    model = system.model
    out = [f"{system.name}"]
    if model is not None and model.source:
        out.append(f"source: {model.source}")
    out.append(f"units: length {system.units['length']}, force {system.units['force']} "
               "(torques in force*length, rotations in rad)")
    out.append(
        f"dims: t={d['t']} q={d['q']} h={d['h']} e={d['e']} p={d['p']}   "
        f"(object freedoms d={dec.G.shape[0]}, rank G={dec.rank_G}, rank J={dec.rank_J})"
    )
    yes = [k for k, v in props.items() if v]
    no = [k for k, v in props.items() if not v]
    out.append(f"properties: {', '.join(yes) or '-'}" + (f"   (not {', '.join(no)})" if no else ""))
    out.append("load w = (" + ", ".join(_fmt(x).strip() for x in system.wrench) + ")")
    out.append("")
    out.append("Load share t_p = -G_K^R w (eq. 15):")
    out.extend(_table(system.layout, [("t_p", dec.t_p)]))
    for key, title, var in (("E", "Active internal forces E (eq. 25)", "y"),
                            ("P", "Preload internal forces P (eq. 27)", "z")):
        basis = getattr(dec, key)
        out.append("")
        if basis.shape[1] == 0:
            out.append(f"{title}: none")
            continue
        anchors = dec.basis_labels(key)
        out.append(f"{title}: {basis.shape[1]} orthonormal columns, "
                   f"{var}_k anchored at " + ", ".join(f"{var}{k + 1}={a}" for k, a in enumerate(anchors)))
        out.extend(_table(system.layout, [(f"{var}{k + 1}", basis[:, k]) for k in range(basis.shape[1])]))
    out.append("")
    if dec.warnings:
        out.append("Warnings:")
        out.extend(f"  - {w}" for w in dec.warnings)
    else:
        out.append("Warnings: none")
    return "\n".join(out)


def response_report(dec: Decomposition, resp: Response) -> str:
    """Contact forces, torques and displacements of one command."""
    system = dec.system
    out = ["Contact forces t = -G_K^R w + E y + P z (eq. 31):"]
    out.extend(_table(system.layout, [("t", resp.t), ("dt", resp.dt)]))
    out.append("")
    out.append(f"  {'joint':<18}{'dq (eq. 26)':>14}{'dq_actual':>14}{'tau':>14}")
    for j, name in enumerate(system.joint_names):
        actual = "-" if resp.dq_actual is None else _fmt(resp.dq_actual[j])
        out.append(f"  {name:<18}{_fmt(resp.dq[j]):>14}{actual:>14}{_fmt(resp.tau[j]):>14}")
    labels = ["dx", "dy", "dz", "rx", "ry", "rz"][: len(resp.du)] if len(resp.du) == 6 else [f"u{i + 1}" for i in range(len(resp.du))]
    out.append("")
    out.append("Object displacement du: " + ", ".join(f"{l}={_fmt(v).strip()}" for l, v in zip(labels, resp.du)))
    if resp.warnings:
        out.extend(f"  - {w}" for w in resp.warnings)
    return "\n".join(out)
