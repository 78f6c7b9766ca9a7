"""The server on a machine with a proxy configured (issue 15).

Every proxy variable (``http_proxy``, ``https_proxy``, ``all_proxy``, ``ws_proxy``, ``socks_proxy``
..., lower and upper case) points at a closed port, and ``no_proxy`` is unset: a connection that
went through the proxy would fail.  The server, in a subprocess, must still serve the explorer
(its relay's connection to Viser on loopback never uses a proxy) and the REST API.  The test's own
clients (the browser, httpx with ``trust_env=False``) connect directly.
"""

from __future__ import annotations


import pytest

from support import wait_connected, wait_for, wait_ms
from support import ServerProcess, free_port, get, no_asgi_errors, ws_open
from support.viser_wire import WireClient

pytestmark = pytest.mark.slow  # a grasp-explorer serve subprocess

PROXY_VARIABLES = ("http_proxy", "https_proxy", "all_proxy", "ws_proxy", "wss_proxy", "socks_proxy", "ftp_proxy")


@pytest.fixture(scope="module")
def proxied(tmp_path_factory):
    closed = free_port()  # nothing listens there
    proxy = f"http://127.0.0.1:{closed}"
    env = {}
    for name in PROXY_VARIABLES:
        value = f"socks5h://127.0.0.1:{closed}" if name.startswith("socks") else proxy
        env[name] = env[name.upper()] = value
    log = tmp_path_factory.mktemp("proxied") / "server.log"
    with ServerProcess(env=env, log=log) as srv:
        assert all(srv.env[k] for k in env) and "no_proxy" not in {k.lower() for k in srv.env}
        yield srv
        no_asgi_errors(srv)


def test_the_explorer_connects_and_shows_a_preset_behind_a_proxy(browser, proxied):
    page = browser.new_page(viewport={"width": 1400, "height": 900})
    try:
        page.goto(proxied.url)
        wait_connected(page)
        page.get_by_text("dims: t=").first.wait_for(timeout=wait_ms(30_000))
        page.get_by_label("Preset", exact=True).first.click()
        page.get_by_role("option", name="bicchi_7_1_simple_gripper", exact=True).click()
        page.get_by_text("dims: t=12 q=1 h=6 e=1 p=5").first.wait_for(timeout=wait_ms(15_000))
    finally:
        page.close()


def test_the_rest_api_and_a_scripted_client_work_behind_a_proxy(proxied):
    assert proxied.health() == 200
    models = get(proxied.url + "/api/models").json()
    assert len(models) >= 1
    r = get(f"{proxied.url}/api/models/{models[0]['id']}")
    assert r.status_code == 200
    with WireClient.connect(proxied.url) as c:  # the relay, from a client that sends no Origin
        assert c.markdown("dims: t=")
    assert wait_for(lambda: not get(proxied.url + "/api/sessions").json()["websockets"], 10, interval=0.1)
    ws_open(proxied.ws_url()).close()


def test_the_relay_never_asks_for_a_proxy():
    """The relay passes proxy=None to websockets (which honours the environment by default since
    websockets 15); on older versions, which never used a proxy, it passes nothing."""
    import inspect

    import websockets.asyncio.client

    from grasp_explorer.frontend import web

    if "proxy" in inspect.signature(websockets.asyncio.client.connect.__init__).parameters:
        assert web.NO_PROXY == {"proxy": None}
    else:  # pragma: no cover
        assert web.NO_PROXY == {}
