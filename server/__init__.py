"""Grasp Explorer: the numerical engine (``server.engine``), the CLI and, later, the REST API.

The engine factorises many small dense matrices.  numpy's and scipy's wheels
each bring an OpenBLAS with its own thread pool, and threads only add wake-up
latency at these sizes (and stalls when the pools oversubscribe the cores), so
unless the user chose otherwise BLAS runs single-threaded in processes that
import this package before numpy.
"""

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
