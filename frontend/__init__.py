"""The Viser explorer (the 3-D scene and its panel); it calls :mod:`grasp_explorer.engine` in-process.

Where things are:

- :mod:`.app` — the Viser server, its settings and its sessions (one :class:`~.tab.Tab` per browser tab);
- :mod:`.web` — the page and the websocket relay on the main HTTP port;
- :mod:`.tab` — one browser tab: session, scene, panels, guarded callbacks, redraws;
- :mod:`.view_state` — what a tab shows, as data: its ViewState and the ForceFrame of one redraw;
- :mod:`.session` — a tab's state (model, sliders, draft, undo), pure Python; :mod:`.edits` — the edits
  of a model document (document in, document out); :mod:`.coordinates` — y and z in a basis;
  :mod:`.dynamics_summary` — the 1996 analysis and transients a tab shows;
- :mod:`.scene` — a package of rooms drawing the model, forces, cones, labels, gizmo and camera from a
  SceneSource, a ViewState and a ForceFrame; :mod:`.geometry` — its geometry;
- :mod:`.presenter` and :mod:`.follower` — presenting to other tabs and following a presenter;
- :mod:`.animation` — the frame clock (one thread draws every tab's animations) and the frame
  budgets shared by all tabs;
- :mod:`.panels` — one module per tab of the panel (Explore, Animate, Dynamics, Optimise, Build, Sweep, Share, Teach), through
  :class:`~.panels.base.TabContext` only;
- :mod:`.sweep_table` — reading and colouring an uploaded sweep table;
- :mod:`.inputs` — checked numbers from the panel; :mod:`.uploads` — the upload size guard.
"""
