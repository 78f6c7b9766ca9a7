"""What the tests share (imported as ``from support import ...``: conftest.py puts tests/ on sys.path).

* :mod:`.waits`: the wait factor ($GRASP_EXPLORER_TEST_WAIT_FACTOR) and :func:`wait_for`, the one poll
  of a condition under a deadline;
* :mod:`.spans`: subspaces compared by principal angles;
* :mod:`.servers`: :class:`LiveServer` (an application under uvicorn in a thread; the ``app_server``
  fixture of conftest.py serves one per module) and :func:`free_port`;
* :mod:`.processes`: ``grasp-explorer serve`` in a subprocess (:class:`ServerProcess`) and its clients;
* :mod:`.browser`: the browser tests' helpers (opening a tab, its rows, screenshots);
* :mod:`.fakes`: a stand-in Viser client; :mod:`.viser_wire`: a scripted client of Viser's websocket;
* :mod:`.bench`: what the benchmarks' smoke tests read in their reports;
* :mod:`.urdf_fd`: a URDF posed by yourdfpy's own forward kinematics and the finite-difference Jacobian
  of a robot model's contacts (``from support.urdf_fd import ...``); :mod:`.random_urdf`: seeded random
  URDF robots as model documents.
"""

from .browser import (ARTIFACTS, CHROMIUM_ARGS, ScaledBrowser, SlowPageWarning, choose, dims_text, open_on_preset,
                      open_tab, opened_tab, painted, row_input, row_of, screen_point, scroll_to, settled_screenshot,
                      shot, tab_of, table_cell, wait_connected)
from .fakes import FakeClient, drawn, offline_tab, same_drawing
from .processes import EXE, ROOT, ServerProcess, get, no_asgi_errors, run_cli, ws_open
from .servers import LiveServer, free_port
from .spans import assert_in_span, assert_same_span, max_angle
from .waits import (PLAYWRIGHT_DEFAULT_MS, WAIT_FACTOR_ENV, scale_default_timeouts, wait_factor, wait_for, wait_ms,
                    wait_s)
