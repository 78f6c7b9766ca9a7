"""The Viser explorer (the 3-D scene and its panel); it calls :mod:`grasp_explorer.engine` in-process.

Where things are:

- :mod:`.app` — the Viser server, its settings and its sessions (one :class:`~.tab.Tab` per browser tab);
- :mod:`.web` — the page and the websocket relay on the main HTTP port;
- :mod:`.tab` — one browser tab: session, scene, panels, guarded callbacks, redraws;
- :mod:`.session` — a tab's state (model, sliders, undo), pure Python;
- :mod:`.scene` — drawing the model, forces, cones, gizmo and camera; :mod:`.geometry` — its geometry;
- :mod:`.animation` — the frame clock (one thread draws every tab's animations) and the frame
  budgets shared by all tabs;
- :mod:`.panels` — one module per tab of the panel (Explore, Animate, Dynamics, Optimise, Build, Sweep);
- :mod:`.sweep_table` — reading and colouring an uploaded sweep table;
- :mod:`.inputs` — checked numbers from the panel; :mod:`.uploads` — the upload size guard.
"""
