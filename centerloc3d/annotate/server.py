"""The annotation tool's web server (Flask): one page, its scripts and styles, and a small JSON API.

Safe by default: bound to 127.0.0.1 (see :func:`serve`); on a loopback
address, requests naming another host are refused (DNS rebinding); a POST
must be JSON from the page's own origin (a page of another site cannot post
to it); every script and style is a file of this package, and the page's
Content-Security-Policy forbids loading anything from elsewhere; frame ids are
looked up in the scanned list and every file opened lies inside ROOT.
"""
from __future__ import annotations

import html
import ipaddress
import sys
import traceback
from pathlib import Path

from flask import Flask, abort, jsonify, request, send_file

from ..constants import CLASS_NAMES
from .store import AnnotateError, Store, size_priors

STATIC = Path(__file__).parent / "static"
CSP = ("default-src 'none'; script-src 'self'; style-src 'self'; img-src 'self'; connect-src 'self'; "
       "base-uri 'none'; form-action 'none'; frame-ancestors 'none'")
LOOPBACK_NAMES = {"localhost", "127.0.0.1", "::1"}


def _is_loopback(host: str) -> bool:
    if host in LOOPBACK_NAMES:
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def _host_name(netloc: str) -> str:
    """The host part of a ``Host`` header (``[::1]:8000`` -> ``::1``, ``localhost:8000`` -> ``localhost``)."""
    if netloc.startswith("["):
        return netloc[1:].split("]", 1)[0]
    return netloc.rsplit(":", 1)[0] if netloc.count(":") == 1 else netloc


def error_page(title: str, message: str, status: int = 200):
    body = (f"<!doctype html><html lang=\"en\"><head><meta charset=\"utf-8\"><title>{html.escape(title)}</title>"
            f"<link rel=\"stylesheet\" href=\"/static/style.css\"></head><body class=\"error-page\">"
            f"<h1>{html.escape(title)}</h1><p id=\"problem\">{html.escape(message)}</p>"
            "<p>Fix the folder and reload this page, or start <code>centerloc3d annotate</code> on another folder. "
            "An SVLD-3D folder holds <code>JPEGImages/</code> (the frames), <code>Calib/</code> (the camera, "
            "official calibration XML) and <code>Annotations/</code> (the labels, written here).</p></body></html>")
    return body, status, {"Content-Type": "text/html; charset=utf-8"}


def create_app(root, checkpoint=None, score_threshold: float | None = None, K: int | None = None,
               bind_host: str = "127.0.0.1") -> Flask:
    """The Flask app of the annotation tool over the SVLD-3D folder ``root``.

    ``bind_host``: the address the server listens on; when it is a loopback
    address only requests addressed to a loopback name are answered.
    """
    store = Store(root, checkpoint=checkpoint, score_threshold=score_threshold, K=K)
    app = Flask(__name__, static_folder=str(STATIC), static_url_path="/static")
    app.config.update(MAX_CONTENT_LENGTH=16 << 20)
    app.json.sort_keys = False
    app.extensions["centerloc3d_store"] = store
    check_host = _is_loopback(bind_host)

    @app.before_request
    def _guard():
        if check_host and not _is_loopback(_host_name(request.host)):
            return jsonify(error=f"refused: this server answers only requests to {bind_host} (Host: {request.host})"), 403
        if request.method == "POST":
            origin = request.headers.get("Origin")
            if origin is not None and origin != request.host_url.rstrip("/"):
                return jsonify(error=f"refused: a request from another site ({origin})"), 403
            if not request.is_json:
                return jsonify(error="expected a JSON body (Content-Type: application/json)"), 415
        return None

    @app.after_request
    def _headers(response):
        response.headers["Content-Security-Policy"] = CSP
        response.headers["X-Content-Type-Options"] = "nosniff"
        response.headers["Referrer-Policy"] = "no-referrer"
        response.headers["Cache-Control"] = "no-store"
        return response

    @app.errorhandler(AnnotateError)
    def _annotate_error(exc: AnnotateError):
        if request.path.startswith("/api/"):
            return jsonify(error=str(exc)), exc.status
        return error_page("Cannot open this folder", str(exc), exc.status)

    @app.errorhandler(Exception)
    def _unexpected(exc: Exception):
        from werkzeug.exceptions import HTTPException

        if isinstance(exc, HTTPException):
            if request.path.startswith("/api/"):
                return jsonify(error=f"{exc.code} {exc.name}: {exc.description}"), exc.code
            return error_page(f"{exc.code} {exc.name}", exc.description or "", exc.code)
        traceback.print_exc(file=sys.stderr)  # the terminal gets the details, the page one clear line
        message = f"unexpected error ({type(exc).__name__}: {exc}); the details are in the server's terminal"
        if request.path.startswith("/api/"):
            return jsonify(error=message), 500
        return error_page("Unexpected error", message, 500)

    @app.get("/")
    def index():
        if store.problem:
            return error_page("Cannot open this folder", store.problem)
        return send_file(STATIC / "index.html", mimetype="text/html")

    @app.get("/api/info")
    def info():
        if store.problem:
            raise AnnotateError(store.problem, status=409)
        return jsonify(root=str(store.root), types=list(CLASS_NAMES), priors=size_priors(),
                       checkpoint=None if store.checkpoint is None else store.checkpoint.name,
                       frames=[{"id": f.id, "saved": f.annotation.is_file()} for f in store.frames],
                       progress=store.progress())

    @app.get("/api/frames/<frame_id>")
    def frame(frame_id):
        return jsonify(store.frame_payload(frame_id))

    @app.get("/api/frames/<frame_id>/image")
    def image(frame_id):
        return send_file(store.image_path(frame_id))

    @app.post("/api/frames/<frame_id>/predict")
    def predict(frame_id):
        return jsonify(boxes=store.predict_boxes(frame_id))

    @app.post("/api/frames/<frame_id>/save")
    def save(frame_id):
        body = request.get_json()
        if not isinstance(body, dict) or "boxes" not in body:
            raise AnnotateError("expected {\"boxes\": [...]}")
        result = store.save(frame_id, body["boxes"])
        return jsonify(**result, progress=store.progress())

    @app.get("/api/progress")
    def progress():
        return jsonify(store.progress())

    @app.get("/favicon.ico")
    def favicon():
        abort(404)

    return app


def make_server(app: Flask, host: str = "127.0.0.1", port: int = 8000):
    """A threaded WSGI server of ``app`` (``port`` 0: any free port; read ``server.server_port``)."""
    from werkzeug.serving import make_server as _make_server

    return _make_server(host, port, app, threaded=True)
