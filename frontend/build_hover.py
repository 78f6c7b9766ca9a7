"""The Build tab's hover preview: where a click on the object will land, and the face normal it will use.

Viser 1.1.1 sends the server clicks (``on_click``, ``scene.on_pointer_event("click" | "rect-select")``)
and drags (``on_drag``), but no hover or pointer-move event.  So the preview is computed in the browser:
a small script (sent once with viser's ``RunJavascriptMessage``) listens to ``pointermove`` on the canvas,
casts the pointer's ray from the page's camera against the object's mesh (the triangles the scene drew,
with the same first-hit Möller–Trumbore rule as :func:`grasp_explorer.frontend.geometry.pick_surface`,
which the server uses for the click), and moves a marker the server drew (``/world/build_hover``: a dot
on the surface and an arrow along the inward normal, as a finger would push) to the hit.  On a planar
model the point is put in z = 0 and the normal in the plane, as the click does; where the click would be
refused (a planar model's top face) or the pointer is off the object, the marker is hidden.  Nothing is
sent to the server while the pointer moves.  The last preview is kept in ``window.__graspHover.last``
(display units) for the tests.
"""

from __future__ import annotations

import json
from typing import Optional

import numpy as np
import trimesh
import viser

from .page import run_js

NODE = "/world/build_hover"
COLOR = (255, 140, 0)

_SCRIPT = r"""
(() => {
  const cfg = __CONFIG__;
  const w = window;
  if (!w.__graspHover) {
    const st = w.__graspHover = {cfg: cfg, last: null};
    const hide = () => {
      const m = w.__viserMutable;
      const node = m && m.nodeRefFromName[st.cfg.node];
      if (node && node.scale.x > 1e-3) {
        node.scale.set(1e-6, 1e-6, 1e-6);
        if (m.requestRender) m.requestRender();
      }
      st.last = null;
    };
    st.hide = hide;
    const meshOf = (root) => {
      let best = null, n = -1;
      root.traverse((o) => {
        const g = o.geometry;
        if (!o.isMesh || !g || !g.attributes || !g.attributes.position || g.attributes.instanceStart) return;
        const count = g.index ? g.index.count : g.attributes.position.count;
        if (count > n) { best = o; n = count; }
      });
      return best;
    };
    const move = (ev) => {
      const c = st.cfg, m = w.__viserMutable;
      if (!c.enabled || !m || !m.camera) { hide(); return; }
      const root = m.nodeRefFromName[c.object], node = m.nodeRefFromName[c.node];
      if (!root || !node) return;
      const mesh = meshOf(root);
      if (!mesh) { hide(); return; }
      const canvas = m.canvas;
      if (!canvas || !(ev.target instanceof HTMLCanvasElement)) { hide(); return; }  // over the panel
      const rect = canvas.getBoundingClientRect();
      const V = m.camera.position.constructor;
      const nx = ((ev.clientX - rect.left) / rect.width) * 2 - 1;
      const ny = -((ev.clientY - rect.top) / rect.height) * 2 + 1;
      mesh.updateMatrixWorld();
      const inv = mesh.matrixWorld.clone().invert();
      const a = new V(nx, ny, -1).unproject(m.camera).applyMatrix4(inv);
      const b = new V(nx, ny, 1).unproject(m.camera).applyMatrix4(inv);
      const d = b.clone().sub(a).normalize();
      const pos = mesh.geometry.attributes.position.array, idx = mesh.geometry.index;
      const tris = idx ? idx.count / 3 : pos.length / 9;
      let bestT = Infinity, bestN = null;
      const v = (i) => [pos[3 * i], pos[3 * i + 1], pos[3 * i + 2]];
      for (let f = 0; f < tris; f++) {
        const i0 = idx ? idx.array[3 * f] : 3 * f, i1 = idx ? idx.array[3 * f + 1] : 3 * f + 1,
              i2 = idx ? idx.array[3 * f + 2] : 3 * f + 2;
        const p0 = v(i0), p1 = v(i1), p2 = v(i2);
        const e1 = [p1[0] - p0[0], p1[1] - p0[1], p1[2] - p0[2]], e2 = [p2[0] - p0[0], p2[1] - p0[1], p2[2] - p0[2]];
        const p = [d.y * e2[2] - d.z * e2[1], d.z * e2[0] - d.x * e2[2], d.x * e2[1] - d.y * e2[0]];
        const det = e1[0] * p[0] + e1[1] * p[1] + e1[2] * p[2];
        if (Math.abs(det) <= 1e-12 * (Math.hypot(e1[0], e1[1], e1[2]) * Math.hypot(e2[0], e2[1], e2[2]) + 1e-300)) continue;
        const inv_ = 1 / det, s = [a.x - p0[0], a.y - p0[1], a.z - p0[2]];
        const u = (s[0] * p[0] + s[1] * p[1] + s[2] * p[2]) * inv_;
        if (u < -1e-9 || u > 1 + 1e-9) continue;
        const q = [s[1] * e1[2] - s[2] * e1[1], s[2] * e1[0] - s[0] * e1[2], s[0] * e1[1] - s[1] * e1[0]];
        const vv = (d.x * q[0] + d.y * q[1] + d.z * q[2]) * inv_;
        if (vv < -1e-9 || u + vv > 1 + 1e-9) continue;
        const t = (e2[0] * q[0] + e2[1] * q[1] + e2[2] * q[2]) * inv_;
        // A tie (an edge or a vertex: equal t to 1e-9) keeps the first face, as pick_surface's first_minimum.
        const tieTol = 1e-9 * Math.max(t, Math.abs(a.x), Math.abs(a.y), Math.abs(a.z));
        if (t > 0 && t < bestT - tieTol) {
          bestT = t;
          const nn = [e1[1] * e2[2] - e1[2] * e2[1], e1[2] * e2[0] - e1[0] * e2[2], e1[0] * e2[1] - e1[1] * e2[0]];
          const l = Math.hypot(nn[0], nn[1], nn[2]) || 1;
          bestN = [-nn[0] / l, -nn[1] / l, -nn[2] / l];  // inward, as pick_surface
        }
      }
      if (bestN === null) { hide(); return; }
      const hit = [a.x + bestT * d.x, a.y + bestT * d.y, a.z + bestT * d.z];
      let n = bestN;
      if (c.planar) {
        hit[2] = 0;
        const l = Math.hypot(n[0], n[1]);
        if (l <= 1e-6) { hide(); return; }
        n = [n[0] / l, n[1] / l, 0];
      }
      node.position.set(hit[0], hit[1], hit[2]);
      const Q = node.quaternion.constructor;
      node.quaternion.copy(new Q().setFromUnitVectors(new V(0, 0, 1), new V(-n[0], -n[1], -n[2])));
      node.scale.set(1, 1, 1);
      node.updateMatrixWorld();
      if (m.requestRender) m.requestRender();
      st.last = {point: hit, normal: n};
    };
    document.addEventListener("pointermove", move, {passive: true});
  }
  w.__graspHover.cfg = cfg;
  if (!cfg.enabled) w.__graspHover.hide();
})();
"""


def _marker() -> trimesh.Trimesh:
    """A dot at the origin and an arrow along +z (the outward normal) ending at it (display units)."""
    dot = trimesh.creation.icosphere(subdivisions=2, radius=0.03)
    shaft = trimesh.creation.cylinder(radius=0.012, segment=[[0, 0, 0.09], [0, 0, 0.3]], sections=16)
    head = trimesh.creation.cone(radius=0.035, height=0.07, sections=16)
    head.apply_transform(trimesh.transformations.rotation_matrix(np.pi, [1, 0, 0]))  # apex down
    head.apply_translation([0, 0, 0.1])
    return trimesh.util.concatenate([dot, shaft, head])


class HoverPreview:
    """The marker and the browser's script for one tab (``enabled`` while a click would add something)."""

    def __init__(self, client: viser.ClientHandle) -> None:
        self.client = client
        self.handle = None
        self.enabled = False
        #: The (enabled, planar) the page's script was last sent (it keeps them until told otherwise).
        self.sent: Optional[tuple[bool, bool]] = None

    def _ensure_node(self) -> None:
        if self.handle is not None and not self.handle._impl.removed:
            return
        frame = self.client.scene.add_frame(NODE, show_axes=False, position=(0.0, 0.0, -1e4))
        m = _marker()
        self.client.scene.add_mesh_simple(f"{NODE}/marker", m.vertices.astype(np.float32), m.faces.astype(np.uint32),
                                          color=COLOR, opacity=0.9)
        self.handle = frame

    def configure(self, enabled: bool, planar: bool) -> None:
        """Show the preview while the pointer is over the object (``enabled``), or hide it."""
        self.enabled = bool(enabled)
        if enabled:
            self._ensure_node()
        elif self.handle is not None:  # no click mode: no marker in the scene (nor in a saved scene)
            if not self.handle._impl.removed:
                self.handle.remove()
            self.handle = None
        if self.sent == (bool(enabled), bool(planar)):
            return
        cfg = {"enabled": bool(enabled), "planar": bool(planar), "object": "/world/object", "node": NODE}
        source = _SCRIPT.replace("__CONFIG__", json.dumps(cfg))
        if run_js(self.client, source):
            self.sent = (bool(enabled), bool(planar))
