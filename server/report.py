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


def _limits(joint: dict) -> str:
    lim = joint.get("limits")
    if not lim:
        return "no limits" if joint["type"] != "continuous" else "continuous"
    lo, hi = lim
    return f"[{'-inf' if lo is None else f'{lo:g}'}, {'inf' if hi is None else f'{hi:g}'}]"


def _axis(axis) -> str:
    names = {(1, 0, 0): "x", (0, 1, 0): "y", (0, 0, 1): "z", (-1, 0, 0): "-x", (0, -1, 0): "-y", (0, 0, -1): "-z"}
    key = tuple(round(float(a), 12) for a in axis)
    return names.get(key, "(" + ", ".join(f"{a:.3g}" for a in axis) + ")")


def robot_report(summary: dict, warnings: list[str] = ()) -> str:
    """A URDF's tree as ``grasp-explorer robot`` prints it: the links indented by their depth with the joint
    that joins each to its parent, then the actuated joints (type, axis, limits) and the links (parent
    joint, whether drawn, the triangles of their meshes when read)."""
    joints = summary["joints"]
    by_parent: dict[str, list[dict]] = {}
    for j in joints:
        by_parent.setdefault(j["parent"], []).append(j)
    moving = [j for j in joints if j["type"] != "fixed"]
    out = [f"{summary['name']}: {len(summary['links'])} links, {len(joints)} joints ({len(moving)} moving, "
           f"{len(summary['actuated'])} actuated), root {summary['root']}", "", "tree:", f"  {summary['root']}"]
    stack = [(j, 2) for j in reversed(by_parent.get(summary["root"], []))]
    while stack:  # depth first, children in the URDF's order
        j, depth = stack.pop()
        kind = j["type"] + (f", mimics {j['mimic']['joint']}" if j.get("mimic") else "")
        out.append(f"{'  ' * depth}{j['child']}  <- {j['name']} ({kind})")
        stack.extend((c, depth + 1) for c in reversed(by_parent.get(j["child"], [])))
    out += ["", f"actuated joints ({len(summary['actuated'])}, the order of J's columns with every one actuated):"]
    index = {j["name"]: j for j in joints}
    for name in summary["actuated"]:
        j = index[name]
        out.append(f"  {name:<28} {j['type']:<11} axis {_axis(j['axis']):<8} limits {_limits(j)}")
    meshes = {m["filename"]: m["triangles"] for m in summary.get("meshes", [])}
    out += ["", f"links ({len(summary['links'])}):"]
    for link in summary["links"]:
        drawn = "visual" if link["visual"] else "no visual"
        out.append(f"  {link['name']:<28} parent joint {link['parent_joint'] or '(root)':<28} {drawn}")
    if meshes:
        out += ["", f"meshes read: {len(meshes)}, {sum(meshes.values()):,} triangles"]
    for w in warnings:
        out.append(f"warning: {w}")
    return "\n".join(out)
