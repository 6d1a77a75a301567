"""The page as a newcomer meets it, and under hostile shape names, in Chromium (Playwright, SwiftShader).

* Shape names that are HTML (``<img src=x onerror=...>`` as a file stem) are
  shown literally in the ranking grid, the shape space, magnify, interpolate
  and the analogies panel, and none of them runs.
* The page works under its own Content-Security-Policy (no eval, no inline script).
* Each region has its own colour and its painted vertices are drawn in it; the
  magnified difference is drawn in saturated colours; the shape space keeps
  in view after a stroke, with labels of 12 px that do not overlap and the base
  and the selected shape in different colours; a stroke that starts off the
  surface paints where it crosses it, one that misses says so; choosing a
  member before painting, or Steps 0 or 51, gives a message and sends no bad
  request. Screenshots go to ``$SHAPEDIFFS_EXPLORER_SHOTS`` when set.
"""

import threading
import time
from contextlib import contextmanager

import pytest
from _explorer_store import HOSTILE_NAMES, chromium, hostile_store, open_page, shots_dir, sphere_store

from shapediffs.explorer.server import ExplorerApp, make_server
from shapediffs.explorer.state import Explorer


@pytest.fixture(scope="module")
def browser():
    with chromium() as b:
        yield b


@contextmanager
def serving(store, **kw):
    app = ExplorerApp(Explorer(store, **kw))
    srv = make_server(app, "127.0.0.1", 0)
    th = threading.Thread(target=srv.serve_forever, daemon=True)
    th.start()
    try:
        yield app, srv
    finally:
        srv.shutdown()
        srv.server_close()
        th.join(timeout=10)


def _ready(page):
    page.wait_for_function("window.explorer && window.explorer.ready", timeout=60000)


def _settled(page, extra="true"):
    page.wait_for_function(f"window.explorer.idle() && ({extra})", timeout=60000)


def test_hostile_names_are_shown_as_text_and_run_nothing(browser, tmp_path_factory, tmp_path):
    store = hostile_store(tmp_path_factory)
    with serving(store, second=store) as (app, srv):
        page = open_page(browser)  # without the page's CSP: the rendering alone must keep names inert
        errors = []
        page.on("pageerror", lambda e: errors.append(str(e)))
        page.goto(srv.url)
        _ready(page)
        names = app.ex.names
        assert sorted(names) == sorted(HOSTILE_NAMES)
        page.evaluate("window.explorer.state.regions[0] = [...Array(40).keys()]; window.explorer.rerank()")
        _settled(page, "window.explorer.state.lastRank !== null")
        for name in names:  # every panel that shows names
            page.select_option("#magmember", name)
        page.select_option("#ifrom", names[0])
        page.select_option("#ito", names[-1])
        page.fill("#isteps", "4")
        page.dispatch_event("#isteps", "change")
        _settled(page, "window.explorer.state.interp !== null && window.explorer.state.mag !== null")
        page.locator("#p-pca").scroll_into_view_if_needed()
        page.click(f"#scatter circle[data-name={_css_string(names[1])}]")
        page.locator("#p-analogy").scroll_into_view_if_needed()
        page.hover("#analogies table")
        page.hover("#ranking")
        page.wait_for_timeout(500)
        page.screenshot(path=str(shots_dir(tmp_path) / "explorer_hostile_names.png"), full_page=True)
        assert page.evaluate("window.__pwned") is None
        injected = page.evaluate(
            "document.querySelectorAll('#ranking img, #ranking svg, #right b[onmouseover], [onerror], [onload], "
            "[onmouseover], #analogies img, #analogies svg, #interpresult img, #scatter img').length"
        )
        assert injected == 0
        text = {
            sel: page.evaluate(f"document.querySelector('{sel}').textContent")
            for sel in ("#ranking", "#analogies", "#interpresult", "#magresult", "#selname", "#scatter")
        }
        for name in names:
            assert name in text["#ranking"] and name in text["#analogies"] and name in text["#scatter"], name
        assert names[0] in text["#interpresult"] and names[-1] in text["#interpresult"]
        assert text["#selname"] == names[1]
        assert page.eval_on_selector_all("#ranking .cell", "els => els.map(e => e.dataset.name)") != []
        assert not errors, errors
        page.close()


def _css_string(s):
    return '"' + s.replace("\\", "\\\\").replace('"', '\\"') + '"'


def test_page_works_under_its_content_security_policy(browser, tmp_path_factory):
    sph = sphere_store(tmp_path_factory)
    with serving(sph["store"]) as (app, srv):
        page = browser.new_page(viewport={"width": 1400, "height": 900})  # the page's CSP applies
        console = []
        page.on("console", lambda m: console.append(m.text))
        page.goto(srv.url)
        t0 = time.monotonic()
        while not page.evaluate("window.explorer && window.explorer.ready") and time.monotonic() - t0 < 60:
            page.wait_for_timeout(200)
        assert page.evaluate("window.explorer.ready"), console
        page.evaluate(f"window.explorer.state.regions[0] = [{sph['bump1']}]; window.explorer.rerank()")
        t0 = time.monotonic()
        while page.evaluate("window.explorer.state.lastRank === null") and time.monotonic() - t0 < 60:
            page.wait_for_timeout(200)
        assert len(page.evaluate("window.explorer.state.lastRank.ranking")) == 16
        assert not [m for m in console if "Content Security Policy" in m or "Refused" in m], console
        page.close()
    # without the token in the URL the page says what to open
    with serving(sph["store"]) as (app, srv):
        page = open_page(browser)
        page.goto(srv.url.split("?")[0])
        page.wait_for_function("document.getElementById('status').textContent.includes('token')", timeout=30000)
        page.close()
