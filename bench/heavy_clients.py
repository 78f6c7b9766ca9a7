"""Clients posting one body to ``/api/optimize`` from a process of their own, until a time is up.

``python bench/heavy_clients.py PORT CLIENTS SECONDS [--leave] [--path /api/export/html]`` with the
request body on stdin (``--path``: another route to post to).
Each client posts the body again and again, sleeping for the ``Retry-After`` of a 429; it prints
``ready`` once its threads are waiting, starts them all at once, and at the end prints every
answer as JSON: a list of ``[status, retry_after]``.

Without ``--leave`` a client keeps one connection and waits for every answer (a 504 past the
server's deadline included).  With ``--leave`` it opens a connection per request and gives up
when the time is up: that answer is ``"gave up"`` (the client has gone; a bounded server cancels
its work).  Used by ``bench/bench_api.py --bounds`` and ``tests/test_bounded_requests.py``.
"""

from __future__ import annotations

import http.client
import json
import socket
import sys
import threading
import time


def main(argv: list[str]) -> None:
    leave = "--leave" in argv
    argv = list(argv)
    path = "/api/optimize"
    if "--path" in argv:
        i = argv.index("--path")
        path = argv[i + 1]
        del argv[i:i + 2]
    args = [a for a in argv if a != "--leave"]
    port, n, secs = int(args[0]), int(args[1]), float(args[2])
    body = sys.stdin.buffer.read()
    out: list[list] = []
    lock, go = threading.Lock(), threading.Event()

    def post(c: http.client.HTTPConnection) -> tuple[object, object]:
        c.request("POST", path, body, {"content-type": "application/json"})
        r = c.getresponse()
        r.read()
        return r.status, r.getheader("retry-after")

    def client() -> None:
        kept = None if leave else http.client.HTTPConnection("127.0.0.1", port, timeout=60)
        go.wait()
        stop = time.monotonic() + secs
        while time.monotonic() < stop:
            if kept is not None:
                status, after = post(kept)
            else:
                c = http.client.HTTPConnection("127.0.0.1", port, timeout=max(0.1, stop - time.monotonic()))
                try:
                    status, after = post(c)
                except (socket.timeout, TimeoutError, OSError):
                    status, after = "gave up", None
                finally:
                    c.close()
            with lock:
                out.append([status, after])
            if status == 429:
                time.sleep(min(float(after), max(0.0, stop - time.monotonic())))

    threads = [threading.Thread(target=client) for _ in range(n)]
    for t in threads:
        t.start()
    print("ready", flush=True)
    go.set()
    for t in threads:
        t.join()
    print(json.dumps(out), flush=True)


if __name__ == "__main__":
    main(sys.argv[1:])
