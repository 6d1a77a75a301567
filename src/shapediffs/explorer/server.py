"""The explorer's HTTP server: a JSON API over :class:`~shapediffs.explorer.state.Explorer` and the page.

Routes (JSON in and out; ``POST`` bodies at most :data:`MAX_BODY` bytes)::

    GET  /                      the single-page app (static files of this package only)
    GET  /api/meta              names, base, skipped shapes, defaults, map quality scores
    GET  /api/base              the base as drawn (decimated when large)
    GET  /api/member?name=N     a member as drawn, with its local area change per vertex
                                (``&store=second``: a shape of the second store, plain)
    POST /api/paint             {region, points, radius, erase} or {region, seed: [x,y,z], radius, erase}
    POST /api/rank              {regions, like?, weights, combine, order, top}
    POST /api/magnify           {regions, member, factor, literal, weights, top}
    POST /api/interpolate       {regions, from, to, steps, weights}
                                (weights: {area, conformal, extrinsic, offset}, each optional,
                                defaults 1, 1, 0, 0: KindWeights.to_dict)
    GET  /api/pca?kind=K        PCA coordinates and explained variance
    GET  /api/variability?kind=K
    GET  /api/analogies?area=A&conformal=C&extrinsic=E&offset=O
                                matches with the second store (the singular values weighed)
    POST /api/synthesize        {form: magnify|interpolate|pca|analogy|mean, ...}: the shape made from the
                                differences (vertices in the base's display order: the base's faces draw it)
    POST /api/ply               {what: region|variability|magnify|interpolate|distortion, ...}: a coloured PLY
    POST /api/reload            {}: read the store's completed entries again (shapes computed since)

Who may ask (:class:`Access`, checked before any route): every request
must carry a ``Host`` naming the bound address or a loopback name
(``localhost``, ``127.0.0.1``, ``[::1]``, any port: a DNS-rebinding page's
own host name is refused); every ``/api/`` request the per-launch token
(header ``X-Shapediffs-Token``, which the page reads from the ``?token=`` of
the printed URL); every ``POST`` ``Content-Type: application/json`` and, when
the browser sends one, an ``Origin`` equal to the page's. Refusals are 403
(415 for the content type) with a one-line ``{"error": "..."}``.

Nothing writes to the store or reads outside it: the store is opened
read-only and the static files are a fixed list. A malformed request (bad
JSON, NaN, out-of-range vertex, unknown name, oversized body, nesting too
deep) gets a 4xx reply ``{"error": "..."}`` and the server goes on; an
unexpected failure gets a 500 with the same shape.
"""

from __future__ import annotations

import hashlib
import hmac
import ipaddress
import json
import re
import secrets
import socket
import sys
import threading
from base64 import b64encode
from dataclasses import dataclass
from http import HTTPStatus
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from urllib.parse import parse_qs, urlparse

import numpy as np

from ..collection.reestimate import QUALITY_ATTEMPT
from ..matching.quality import score_text
from .display import colored_ply, display_mesh
from .requests import RequestError, request_weights
from .state import Explorer

__all__ = ["LOOPBACK", "MAX_BODY", "TOKEN_HEADER", "Access", "ExplorerApp", "make_server"]

#: Largest accepted request body (bytes): a region of every vertex of a 100K-vertex mesh fits.
MAX_BODY = 4 * 1024 * 1024
STATIC = Path(__file__).parent / "static"
_TYPES = {
    ".html": "text/html; charset=utf-8",
    ".js": "text/javascript; charset=utf-8",
    ".css": "text/css; charset=utf-8",
    ".txt": "text/plain; charset=utf-8",
}
LOOPBACK = ("127.0.0.1", "localhost", "::1")
#: The request header carrying the per-launch token.
TOKEN_HEADER = "X-Shapediffs-Token"


@dataclass(frozen=True)
class Access:
    """Who the server answers: the per-launch token and the ``Host`` names accepted.

    Parameters
    ----------
    token : str
        Compared (in constant time) with the ``X-Shapediffs-Token`` header of each API request.
    hosts : frozenset of str or None
        Host names accepted in the ``Host`` header (any port), lower case,
        IPv6 without brackets; ``None``: any (the server listens on every
        interface and the token is the only guard).
    """

    token: str
    hosts: frozenset | None

    @classmethod
    def for_bind(cls, host: str, token: str | None = None) -> Access:
        """The access of a server bound to ``host``: loopback names and that address (a new token by default)."""
        token = secrets.token_urlsafe(24) if token is None else token
        if host in ("", "0.0.0.0", "::"):
            return cls(token, None)
        return cls(token, frozenset({*LOOPBACK, host.lower().strip("[]")}))

    def host_ok(self, value) -> bool:
        """Whether a ``Host`` header (``name``, ``name:port``, ``[v6]:port``) names an accepted host."""
        if self.hosts is None:
            return True
        m = re.fullmatch(r"\[([0-9A-Fa-f:.]+)\](?::\d+)?|([^:\[\]]+)(?::\d+)?", value or "")
        if m is None:
            return False
        name = (m.group(1) or m.group(2)).lower().rstrip(".")
        return name in self.hosts or _is_loopback_ip(name)

    def token_ok(self, value) -> bool:
        return isinstance(value, str) and hmac.compare_digest(value.encode(), self.token.encode())


def _is_loopback_ip(name) -> bool:
    try:
        return ipaddress.ip_address(name).is_loopback
    except ValueError:
        return False


def _reject_constant(c):
    raise RequestError(f"numbers must be finite (got {c})")


class _View:
    """The API on one snapshot of a store (one :class:`Explorer`): request dicts in, reply dicts or bytes out."""

    def __init__(self, explorer: Explorer, base_faces: int, member_faces: int):
        self.ex = explorer
        self.base_display = display_mesh(explorer.base_mesh, base_faces)
        self.member_faces = member_faces
        self._members = {}
        self._lock = threading.Lock()
        V = np.asarray(explorer.base_mesh.vertices)
        self.diagonal = float(np.linalg.norm(V.max(0) - V.min(0)))
        self.static = {p.relative_to(STATIC).as_posix(): p for p in STATIC.rglob("*") if p.is_file()}

    # -- helpers --------------------------------------------------------

    @staticmethod
    def _weights(req):
        return request_weights(req.get("weights"))

    @staticmethod
    def _top(req):
        top = req.get("top", 0)
        if isinstance(top, bool) or not isinstance(top, int) or not 0 <= top <= 100000:
            raise RequestError(f"top must be an integer >= 0, got {top!r}")
        return top

    def _values(self, v):
        return self.base_display.sample(v)

    def member_display(self, name):
        self.ex.index(name)
        with self._lock:
            if name not in self._members:
                mesh = self.ex.mesh(name)
                self._members[name] = display_mesh(mesh, self.member_faces)
            return self._members[name]

    # -- GET ------------------------------------------------------------

    def meta(self) -> dict:
        ex = self.ex
        return {
            "store": ex.label,
            "names": ex.names,
            "base": ex.base,
            "skipped": {n: why.replace(ex.store.location, ex.label) for n, why in ex.skipped.items()},
            "n_vertices": ex.n_vertices,
            "k": ex.basis.size,
            "basis": ex.store.parameters["basis"],
            # compute --base limit: the differences are to the limit shape, drawn on the base (a member)
            "limit": bool(ex.store.metadata.get("limit")),
            "brush_radius": 0.06 * self.diagonal,
            "geodesic_radius": 0.15 * self.diagonal,
            "diagonal": self.diagonal,
            "has_second": ex.second is not None,
            "has_extrinsic": ex.diffs.extrinsic is not None,
            # the kinds of differences the store holds (STORED_KINDS order): the pickers list these
            "kinds": list(ex.diffs.kinds),
            "base_decimated": self.base_display.decimated,
            # name -> the ground-truth-free score of its estimated map (stores with scored maps)
            "quality": {n: q["score"] for n, q in ex.diffs.quality.items()},
            # name -> that score as every message shows it (matching.quality.score_text), what the page shows
            "score_text": {n: score_text(q["score"]) for n, q in ex.diffs.quality.items()},
            # name -> the re-estimate kept for a map whose first estimate was judged bad (collection.reestimate)
            "reestimated": {
                n: q[QUALITY_ATTEMPT] for n, q in ex.diffs.quality.items() if q.get(QUALITY_ATTEMPT, "first") != "first"
            },
        }

    def base(self) -> dict:
        """The base as drawn; ``to_full`` (decimated only): each drawn vertex's full-mesh vertex."""
        d = self.base_display
        return {**d.payload(), **({"to_full": d.to_full.tolist()} if d.decimated else {})}

    def second_member(self, name) -> dict:
        """A shape of the second store as drawn (plain grey: its differences live on the other base)."""
        with self._lock:
            key = ("second", name)
            if key not in self._members:
                self._members[key] = display_mesh(self.ex.second_mesh(name), self.member_faces)
            d = self._members[key]
        return {"name": name, **d.payload(), "values": [0.0] * d.vertices.shape[0]}

    def member(self, name) -> dict:
        d = self.member_display(name)
        T = self.ex.correspondence(name)
        on_base = d.to_full if T is None else T[d.to_full]
        uniq, inv = np.unique(on_base, return_inverse=True)
        vals = self.ex.distortion(name, uniq)[inv]
        out = {"name": name, **d.payload()}
        out["values"] = np.round(vals, 6).tolist()
        return out

    def pca(self, kind) -> dict:
        return self.ex.pca(kind)

    def variability(self, kind) -> dict:
        v = self.ex.variability(kind)
        return {"kind": kind, "values": self._values(v), "max": float(v.max()), "min": float(v.min())}

    def analogies(self, query) -> dict:
        return self.ex.analogies(request_weights(query, query=True))

    # -- POST -----------------------------------------------------------

    def paint(self, req) -> dict:
        erase = bool(req.get("erase", False))
        if "seed" in req:
            vertex = self.nearest(req["seed"])
            region = self.ex.seed(req.get("region", []), vertex, req.get("radius"), erase=erase)
            return {"region": region.tolist(), "seed_vertex": vertex}
        points = req.get("points")
        if isinstance(points, list) and len(points) > 10000:
            raise RequestError("at most 10000 stroke points per request")
        region = self.ex.paint(req.get("region", []), points, req.get("radius"), erase=erase)
        return {"region": region.tolist()}

    def nearest(self, point) -> int:
        try:
            p = np.asarray(point, dtype=np.float64)
        except (TypeError, ValueError):
            raise RequestError("a seed is a point [x, y, z]") from None
        if p.shape != (3,) or not np.isfinite(p).all():
            raise RequestError("a seed is a point [x, y, z] of finite numbers")
        V = np.asarray(self.ex.base_mesh.vertices)
        return int(np.argmin(((V - p) ** 2).sum(1)))

    def rank(self, req) -> dict:
        regions = req.get("regions")
        res = self.ex.rank(
            regions,
            like=req.get("like"),
            weights=self._weights(req),
            combine=req.get("combine", "sum"),
            order=req.get("order", "similar"),
            top=self._top(req),
        )
        res["values"] = self._values(res["values"])
        res["dominant"] = res["dominant"][self.base_display.to_full].tolist()
        return res

    def magnify(self, req) -> dict:
        res = self.ex.magnify(
            req.get("regions"),
            req.get("member"),
            req.get("factor", 2.0),
            weights=self._weights(req),
            literal=bool(req.get("literal", False)),
            top=self._top(req),
        )
        res["values"] = self._values(res["values"])
        return res

    def interpolate(self, req) -> dict:
        res = self.ex.interpolate(
            req.get("regions"), req.get("from"), req.get("to"), req.get("steps", 5), weights=self._weights(req)
        )
        res["values"] = [self._values(v) for v in res["values"]]
        return res

    def synthesize(self, req) -> dict:
        """A synthesised shape: its vertices at the base's display vertices, and what it is near."""
        s = self.ex.synthesize(req)
        X = np.asarray(s.mesh.vertices)[self.base_display.to_full]
        return {**s.to_dict(), "vertices": np.round(X, 5).ravel().tolist()}

    def ply(self, req) -> bytes:
        """The function on screen, on the full mesh, as a coloured PLY."""
        what = req.get("what")
        if what == "region":
            return colored_ply(self.ex.base_mesh, self.ex.region_values(req.get("regions")), name="Reds")
        if what == "variability":
            return colored_ply(self.ex.base_mesh, self.ex.variability(req.get("kind", "area")))
        if what == "magnify":
            v = self.ex.magnify(
                req.get("regions"),
                req.get("member"),
                req.get("factor", 2.0),
                weights=self._weights(req),
                literal=bool(req.get("literal", False)),
            )["values"]
            m = float(np.abs(v).max()) or 1.0
            return colored_ply(self.ex.base_mesh, v, name="RdBu_r", vmin=-m, vmax=m)
        if what == "interpolate":
            step = req.get("step", 0)
            res = self.ex.interpolate(
                req.get("regions"), req.get("from"), req.get("to"), req.get("steps", 5), weights=self._weights(req)
            )
            if isinstance(step, bool) or not isinstance(step, int) or not 0 <= step < res["steps"]:
                raise RequestError(f"step must be an integer in 0..{res['steps'] - 1}")
            v = res["values"][step]
            m = float(np.abs(v).max()) or 1.0
            return colored_ply(self.ex.base_mesh, v, name="RdBu_r", vmin=-m, vmax=m)
        if what == "distortion":
            name = req.get("name")
            mesh = self.ex.mesh(name)
            T = self.ex.correspondence(name)
            on_base = np.arange(mesh.n_vertices) if T is None else T
            uniq, inv = np.unique(on_base, return_inverse=True)
            v = self.ex.distortion(name, uniq)[inv]
            return colored_ply(mesh, v, name="RdBu_r", vmin=-1, vmax=1)
        raise RequestError("what must be one of region, variability, magnify, interpolate, distortion")

    # -- dispatch -------------------------------------------------------

    def get(self, path, query):
        """The reply to ``GET path?query`` (``None``: no such route); one handler per route, by path."""
        q = {k: v[-1] for k, v in query.items()}
        routes = {
            "/api/meta": self.meta,
            "/api/base": self.base,
            "/api/member": lambda: (
                self.second_member(q.get("name")) if q.get("store") == "second" else self.member(q.get("name"))
            ),
            "/api/pca": lambda: self.pca(q.get("kind", "area")),
            "/api/variability": lambda: self.variability(q.get("kind", "area")),
            "/api/analogies": lambda: self.analogies(q),
        }
        f = routes.get(path)
        return None if f is None else f()

    def post(self, path, req):
        """The reply to ``POST path`` with the JSON object ``req`` (``None``: no such route)."""
        if not isinstance(req, dict):
            raise RequestError("the request body must be a JSON object")
        routes = {
            "/api/paint": self.paint,
            "/api/rank": self.rank,
            "/api/magnify": self.magnify,
            "/api/interpolate": self.interpolate,
            "/api/synthesize": self.synthesize,
            "/api/ply": self.ply,
        }
        f = routes.get(path)
        return None if f is None else f(req)


class ExplorerApp:
    """The explorer's API on a store: request dicts in, reply dicts (or bytes) out.

    Each request is answered by the current snapshot of the store (a
    :class:`_View` of one :class:`Explorer`); :meth:`reload` reads the store's
    completed entries again (say, while ``compute`` is still writing it) and
    swaps the snapshot, so a request never mixes two. Unknown attributes
    (``ex``, ``member``, ``rank``, ...) are those of the current snapshot.

    Parameters
    ----------
    explorer : Explorer
    base_faces, member_faces : int
        Face budgets above which the base / members are decimated for display.
    """

    def __init__(self, explorer: Explorer, *, base_faces: int = 60000, member_faces: int = 6000):
        self._faces = (base_faces, member_faces)
        self._view = _View(explorer, base_faces, member_faces)
        self._reload_lock = threading.Lock()

    def __getattr__(self, name):
        if name.startswith("_"):
            raise AttributeError(name)
        return getattr(self._view, name)

    def reload(self) -> dict:
        """Read the store again; the new snapshot answers the requests from now on."""
        with self._reload_lock:
            old = self._view.ex
            ex = Explorer(old.store.location, t=old.t, second=old.second)
            self._view = _View(ex, *self._faces)
        return self._view.meta()

    def get(self, path, query):
        return self._view.get(path, query)

    def post(self, path, req):
        if path == "/api/reload":
            return self.reload()
        return self._view.post(path, req)


def _page_policy(index_html: bytes) -> str:
    """The page's Content-Security-Policy: its own files only, the inline import map by its hash."""
    m = re.search(rb'<script type="importmap">(.*?)</script>', index_html, re.S)
    digest = "" if m is None else f" 'sha256-{b64encode(hashlib.sha256(m.group(1)).digest()).decode()}'"
    return (
        f"default-src 'self'; script-src 'self'{digest}; style-src 'self'; img-src 'self' blob: data:; "
        "connect-src 'self'; object-src 'none'; base-uri 'none'; form-action 'none'; frame-ancestors 'none'"
    )


class _Handler(BaseHTTPRequestHandler):
    server_version = "shapediffs-explorer"
    protocol_version = "HTTP/1.1"
    timeout = 60  # a client that stops sending is dropped, its thread freed

    def setup(self):
        super().setup()
        # headers and body go out in separate writes: without this, Nagle's algorithm and the
        # client's delayed ACK add ~40 ms to every reply on a kept-alive connection
        self.connection.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)

    def log_message(self, fmt, *args):  # quiet by default; errors are logged in _error
        if getattr(self.server, "verbose", False):
            super().log_message(fmt, *args)

    @property
    def app(self) -> ExplorerApp:
        return self.server.app

    def _send(self, status, body: bytes, ctype: str, extra=None):
        self.send_response(status)
        self.send_header("Content-Type", ctype)
        self.send_header("Content-Length", str(len(body)))
        self.send_header("Cache-Control", "no-store")
        self.send_header("X-Content-Type-Options", "nosniff")
        self.send_header("Referrer-Policy", "no-referrer")
        self.send_header("X-Frame-Options", "DENY")
        self.send_header("Content-Security-Policy", self.server.policy)
        for k, v in (extra or {}).items():
            self.send_header(k, v)
        self.end_headers()
        self.wfile.write(body)

    def _json(self, status, obj):
        self._send(status, json.dumps(obj, allow_nan=False).encode(), "application/json")

    def _error(self, status, msg):
        self._json(status, {"error": msg})

    def _refusal(self, path, post: bool):
        """Why this request is refused (status, message), or ``None``: Host, token, Origin, content type."""
        access: Access = self.server.access
        host = self.headers.get("Host")
        if not access.host_ok(host):
            return HTTPStatus.FORBIDDEN, (
                f"Host {host!r} refused: the explorer answers only at the address it listens on or at "
                f"localhost / 127.0.0.1 / [::1] (open the URL that `shapediffs serve` printed)"
            )
        if path.startswith("/api/") and not access.token_ok(self.headers.get(TOKEN_HEADER)):
            return HTTPStatus.FORBIDDEN, (
                "missing or wrong token: open the URL that `shapediffs serve` printed (it ends in ?token=...)"
            )
        if not post:
            return None
        origin = self.headers.get("Origin")
        if origin is not None and origin.lower() != f"http://{host}".lower():
            return HTTPStatus.FORBIDDEN, f"cross-origin request from {origin!r} refused"
        ctype = (self.headers.get("Content-Type") or "").split(";")[0].strip().lower()
        if ctype != "application/json":
            return HTTPStatus.UNSUPPORTED_MEDIA_TYPE, (
                f"a POST must be Content-Type: application/json, got {ctype or 'none'!r}"
            )
        return None

    def _run(self, f):
        try:
            out = f()
        except (RequestError, ValueError, KeyError, IndexError, TypeError) as exc:
            msg = str(exc.args[0]) if isinstance(exc, KeyError) and exc.args else str(exc)
            return self._error(HTTPStatus.BAD_REQUEST, msg)
        except Exception as exc:  # noqa: BLE001 (keep serving whatever one request did)
            print(f"shapediffs serve: internal error on {self.path}: {type(exc).__name__}: {exc}", file=sys.stderr)
            return self._error(HTTPStatus.INTERNAL_SERVER_ERROR, f"internal error ({type(exc).__name__}: {exc})")
        if out is None:
            return self._error(HTTPStatus.NOT_FOUND, f"no such endpoint: {self.path}")
        if isinstance(out, bytes):
            return self._send(
                HTTPStatus.OK,
                out,
                "application/octet-stream",
                {"Content-Disposition": 'attachment; filename="explorer.ply"'},
            )
        try:
            body = json.dumps(out, allow_nan=False).encode()
        except ValueError:
            return self._error(
                HTTPStatus.UNPROCESSABLE_ENTITY,
                "the result is not finite (the store's numbers overflow for this request): try smaller inputs",
            )
        return self._send(HTTPStatus.OK, body, "application/json")

    def do_GET(self):
        u = urlparse(self.path)
        if (refused := self._refusal(u.path, post=False)) is not None:
            return self._error(*refused)
        if u.path.startswith("/api/"):
            return self._run(lambda: self.app.get(u.path, parse_qs(u.query)))
        name = "index.html" if u.path in ("/", "/index.html") else u.path.removeprefix("/static/")
        p = (
            self.app.static.get(name)
            if u.path == "/" or u.path.startswith("/static/") or name == "index.html"
            else None
        )
        if p is None:
            return self._error(HTTPStatus.NOT_FOUND, f"no such file: {u.path}")
        self._send(HTTPStatus.OK, p.read_bytes(), _TYPES.get(p.suffix, "application/octet-stream"))

    def do_POST(self):
        u = urlparse(self.path)
        try:
            n = int(self.headers.get("Content-Length", ""))
        except ValueError:
            self.close_connection = True
            return self._error(HTTPStatus.LENGTH_REQUIRED, "a POST needs a Content-Length header")
        if n < 0 or n > MAX_BODY:
            self.close_connection = True  # the body is not read
            return self._error(HTTPStatus.REQUEST_ENTITY_TOO_LARGE, f"request body of {n} bytes exceeds {MAX_BODY}")
        raw = self.rfile.read(n)
        if (refused := self._refusal(u.path, post=True)) is not None:
            return self._error(*refused)

        def handle():
            try:
                req = json.loads(raw.decode("utf-8"), parse_constant=_reject_constant)
            except (UnicodeDecodeError, json.JSONDecodeError) as exc:
                raise RequestError(f"the request body is not valid JSON ({exc})") from None
            except RecursionError:
                raise RequestError("the request body is nested too deeply") from None
            return self.app.post(u.path, req)

        self._run(handle)


class _Server(ThreadingHTTPServer):
    daemon_threads = True
    request_queue_size = 128  # the default 5 resets connections of clients arriving together

    def __init__(self, *args, **kw):
        super().__init__(*args, **kw)
        # one BLAS thread while serving: a request's products are small (n x k, k x k), and on a
        # busy machine threaded BLAS made them 10-20x slower; restored by server_close
        from threadpoolctl import threadpool_limits

        self._blas = threadpool_limits(limits=1)

    def server_close(self):  # also called by the base class when the bind fails, before _blas exists
        super().server_close()
        if getattr(self, "_blas", None) is not None:
            self._blas.restore_original_limits()
            self._blas = None


class _Server6(_Server):
    address_family = socket.AF_INET6


def make_server(
    app: ExplorerApp, host: str = "127.0.0.1", port: int = 8080, *, token: str | None = None, verbose: bool = False
):
    """A threading HTTP server for ``app`` (call ``serve_forever``; ``port=0`` picks a free port).

    ``host`` may be IPv4 or IPv6 (``::1``). The server's ``access``
    (:class:`Access`) holds the token (a new random one unless given) and
    ``url`` the page's address with it.
    """
    cls = _Server6 if ":" in host else _Server
    srv = cls((host, port), _Handler)
    srv.app = app
    srv.verbose = verbose
    srv.access = Access.for_bind(host, token)
    srv.policy = _page_policy((STATIC / "index.html").read_bytes())
    shown = f"[{host}]" if ":" in host else host
    srv.url = f"http://{shown}:{srv.server_address[1]}/?token={srv.access.token}"
    return srv
