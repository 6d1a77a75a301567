"""The page as a newcomer meets it, and under hostile shape names, in Chromium (Playwright, SwiftShader).

* Shape names that are HTML (``<img src=x onerror=...>`` as a file stem) are
  shown literally in the ranking grid, the shape space, magnify, interpolate
  and the analogies panel, and none of them runs.
* The page works under its own Content-Security-Policy (no eval, no inline script).
* A host name that resolves to loopback but is not the explorer's gets 403;
  a page on another origin can neither make the server reload or compute
  nor read its replies.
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
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

import numpy as np
import pytest
from _explorer_store import HOSTILE_NAMES, chromium, hostile_store, open_page, serving, shots_dir, sphere_store


@pytest.fixture(scope="module")
def browser():
    with chromium() as b:
        yield b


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


def _pixels(png, kind):
    """Pixels of a screenshot that are strongly red, strongly blue, or of any strong colour (``kind``)."""
    from PIL import Image

    a = np.asarray(Image.open(png).convert("RGB")).astype(int)
    r, g, b = a[..., 0], a[..., 1], a[..., 2]
    if kind == "red":
        return int(((r > 150) & (g < 110) & (b < 110)).sum())
    if kind == "blue":
        return int(((b > 120) & (b - r > 70) & (b - g > 20)).sum())
    return int((a.max(-1) - a.min(-1) > 90).sum())


def _drag(page, points, steps=12):
    page.mouse.move(*points[0])
    page.mouse.down()
    for p in points[1:]:
        page.mouse.move(*p, steps=steps)
    page.mouse.up()


def test_what_a_newcomer_meets(browser, tmp_path_factory, tmp_path):
    sph = sphere_store(tmp_path_factory)
    shots = shots_dir(tmp_path)
    with serving(sph["store"]) as (app, srv):
        page = open_page(browser)
        bad, errors = [], []
        page.on("response", lambda r: bad.append((r.status, r.url)) if r.status >= 400 else None)
        page.on("pageerror", lambda e: errors.append(str(e)))
        page.goto(srv.url)
        _ready(page)
        status = lambda: page.locator("#status").inner_text()  # noqa: E731

        # a member, From and To chosen before painting: a hint where the result goes, no request sent
        page.select_option("#magmember", "sphere_05")
        page.select_option("#ifrom", "sphere_01")
        page.select_option("#ito", "sphere_13")
        page.wait_for_timeout(300)
        assert "paint a region first" in page.locator("#magresult").inner_text()
        assert "paint a region first" in page.locator("#interpresult").inner_text()
        page.select_option("#show", "magnify")
        page.click("#exp-ply")
        assert "paint a region first" in status()
        page.select_option("#show", "region")
        # Steps outside 2..50 are refused with the range, not clamped
        for v in ("0", "51", "2.5", ""):
            page.fill("#isteps", v)
            page.dispatch_event("#isteps", "change")
            assert "from 2 to 50" in page.locator("#interpresult").inner_text(), v
            assert "from 2 to 50" in status(), v
        page.fill("#isteps", "5")
        page.dispatch_event("#isteps", "change")
        assert not bad, bad

        # a stroke that misses the shape says so; one that starts off it paints where it crosses it
        V = app.ex.base_mesh.vertices
        b1, b2 = V[sph["bump1"]], V[sph["bump2"]]
        page.evaluate("(d) => window.explorer.viewFrom(d)", ((b1 + b2) / 2 + [0, 0, 0.1]).tolist())
        box = page.locator("#baseview").bounding_box()
        corner = (box["x"] + 8, box["y"] + 8)
        _drag(page, [corner, (box["x"] + 60, box["y"] + 12)])
        assert "did not touch the shape" in status()
        at = lambda p: (lambda q: (q["x"], q["y"]))(page.evaluate("(p) => window.explorer.project(p)", p.tolist()))  # noqa: E731
        p1 = at(b1 * 1.1)
        _drag(page, [(box["x"] + 8, p1[1]), (p1[0] + 25, p1[1])], steps=30)
        _settled(page, "window.explorer.state.lastRank !== null")
        region1 = page.evaluate("window.explorer.state.regions[0]")
        assert sph["bump1"] in region1 and sph["bump2"] not in region1
        # the shape space is still in view, beside nothing scrolled
        assert page.evaluate("document.getElementById('right').scrollTop") == 0
        assert page.evaluate("document.getElementById('scatter').getBoundingClientRect().bottom") <= 900

        # a second region, in another colour; every painted vertex drawn in its region's colour
        page.click("#addregion")
        p2 = at(b2 * 1.1)
        _drag(page, [(p2[0] - 25, p2[1]), (p2[0] + 25, p2[1])])
        _settled(page, "window.explorer.state.lastRank && window.explorer.state.lastRank.regions.length === 2")
        regions = page.evaluate("window.explorer.state.regions")
        assert sph["bump2"] in regions[1] and sph["bump2"] not in regions[0]
        colours = np.array(page.evaluate("window.explorer.baseColours()")).reshape(-1, 3)
        for i, reg in enumerate(regions):
            want = page.evaluate(f"window.explorer.regionColour({i})")
            np.testing.assert_allclose(colours[reg], np.tile(want, (len(reg), 1)), atol=1e-6)
        assert page.evaluate("window.explorer.regionColour(0)") != page.evaluate("window.explorer.regionColour(1)")
        legend = page.locator("#legend").inner_text()
        assert "region 1" in legend and "region 2" in legend and "painted" in legend
        page.wait_for_function("window.explorer.state.cells.every(c => c.view)", timeout=60000)
        page.wait_for_timeout(300)
        page.screenshot(path=str(shots / "explorer_two_regions.png"))
        page.locator("#baseview").screenshot(path=str(tmp_path / "regions.png"))
        assert _pixels(tmp_path / "regions.png", "red") > 300 and _pixels(tmp_path / "regions.png", "blue") > 300

        # the magnified difference in saturated colours
        page.evaluate("(d) => window.explorer.viewFrom(d)", (b1 + [0, 0, 0.15]).tolist())
        page.select_option("#magmember", "sphere_13")
        page.select_option("#show", "magnify")
        _settled(page, "window.explorer.state.mag && window.explorer.state.mag.member === 'sphere_13'")
        page.wait_for_timeout(300)
        page.locator("#baseview").screenshot(path=str(tmp_path / "magnify.png"))
        assert _pixels(tmp_path / "magnify.png", "any") > 20000  # scaled by the largest |value|: ~10000
        # the interpolated difference too
        page.select_option("#show", "interpolate")
        page.fill("#istep", "4")
        page.dispatch_event("#istep", "input")
        _settled(page, "window.explorer.state.interp !== null")
        page.wait_for_timeout(300)
        page.locator("#baseview").screenshot(path=str(tmp_path / "interpolate.png"))
        assert _pixels(tmp_path / "interpolate.png", "any") > 20000

        # shape space: 12 px labels that do not overlap; the base and the selected shape apart in colour
        page.click("#scatter circle[data-name='sphere_16']")
        page.wait_for_function("window.explorer.state.selected === 'sphere_16'", timeout=30000)
        boxes = page.eval_on_selector_all(
            "#scatter text[pointer-events]",
            "els => els.map(e => { const r = e.getBoundingClientRect(); return [r.left, r.top, r.right, r.bottom]; })",
        )
        assert len(boxes) >= 12
        assert all(b[3] - b[1] >= 11 for b in boxes), boxes
        for i, a in enumerate(boxes):
            for b in boxes[i + 1 :]:
                assert a[2] <= b[0] or b[2] <= a[0] or a[3] <= b[1] or b[3] <= a[1], (a, b)
        fills = page.evaluate(
            "[document.querySelector(\"#scatter circle[data-name='sphere_01']\").getAttribute('fill'), "
            "document.querySelector('#scatter circle.sel').getAttribute('fill')]"
        )
        assert fills[0] != fills[1] and "#d62728" not in fills
        page.locator("#p-pca").scroll_into_view_if_needed()
        page.wait_for_timeout(300)
        page.screenshot(path=str(shots / "explorer_interpolate_pca.png"))
        assert not bad, bad
        assert not errors, errors
        page.close()


class _Attacker(BaseHTTPRequestHandler):
    """A page on another origin that asks the explorer (``?port=``) to reload, rank and export, as it can
    without a preflight: ``no-cors`` POSTs with a ``text/plain`` body, then a readable GET."""

    PAGE = b"""<!doctype html><script>
    const port = new URLSearchParams(location.search).get('port');
    const body = '{"regions": [[1, 2, 3]], "what": "region"}';
    window.done = Promise.all(['reload', 'rank', 'ply'].map((p) => fetch(`http://127.0.0.1:${port}/api/${p}`,
      { method: 'POST', mode: 'no-cors', headers: { 'Content-Type': 'text/plain' }, body }).catch(() => null)))
      .then(() => fetch(`http://127.0.0.1:${port}/api/meta`).then((r) => r.text()).catch((e) => 'blocked: ' + e));
    </script>"""

    def do_GET(self):
        self.send_response(200)
        self.send_header("Content-Type", "text/html")
        self.send_header("Content-Length", str(len(self.PAGE)))
        self.end_headers()
        self.wfile.write(self.PAGE)

    def log_message(self, *args):
        pass


def test_a_page_elsewhere_cannot_use_the_explorer(browser, tmp_path_factory):
    """In Chromium: a host name other than the explorer's that resolves to loopback (``*.localhost``,
    as a DNS-rebinding name would) gets 403 even with the token; a page on another origin cannot make the
    server reload or compute, nor read what it serves."""
    sph = sphere_store(tmp_path_factory)
    with serving(sph["store"]) as (app, srv):
        port, token = srv.server_address[1], srv.access.token
        before = app.ex
        page = browser.new_page()
        replies = []
        page.on("response", lambda r: replies.append((r.url, r.status)))
        r = page.goto(f"http://rebind.localhost:{port}/?token={token}")
        assert r.status == 403 and "Host" in r.text() and "sphere_01" not in r.text()
        r = page.goto(f"http://rebind.localhost:{port}/api/meta")
        assert r.status == 403 and "sphere_01" not in r.text()

        attacker = ThreadingHTTPServer(("127.0.0.1", 0), _Attacker)
        th = threading.Thread(target=attacker.serve_forever, daemon=True)
        th.start()
        try:
            page.goto(f"http://attacker.localhost:{attacker.server_address[1]}/?port={port}")
            read = page.evaluate("window.done")
        finally:
            attacker.shutdown()
            attacker.server_close()
            th.join(timeout=10)
        assert read.startswith("blocked") and "sphere_01" not in read
        assert app.ex is before  # no reload
        page.close()


def test_the_shape_lists_show_the_scores_as_every_message_does(browser, tmp_path):
    """The shape lists show each map's score as the server formats it (``matching.quality.score_text``, sent in
    ``/api/meta`` as ``score_text``): a score of 0.4176 reads 0.418, below the doubtful 0.42, not 0.42."""
    from test_collection_estimate import SMALL, shuffled_collection

    from shapediffs.matching.quality import score_text
    from shapediffs.parallel import compute_store
    from shapediffs.sources import load_source

    folder = tmp_path / "coll"
    shuffled_collection(folder)
    store = tmp_path / "st.zarr"
    compute_store(load_source(folder, maps="estimate"), store, k=10, workers=1, progress=False, matching=SMALL)
    with serving(str(store)) as (app, srv):
        app.ex.diffs.quality["a1"]["score"] = 0.4176  # a score whose two decimals would cross the threshold
        meta = app.meta()
        assert meta["score_text"]["a1"] == "0.418" and meta["quality"]["a1"] == 0.4176
        page = open_page(browser)
        page.goto(srv.url)
        _ready(page)
        shown = page.eval_on_selector_all("#magmember option", "os => os.map(o => o.textContent)")
        assert "a1 (map score 0.418)" in shown, shown
        for n in ("a2", "a3"):
            assert f"{n} (map score {score_text(meta['quality'][n])})" in shown, shown
        page.close()
