"""Static files of the page, compressed once and revalidated cheaply.

Each file is read and compressed (brotli where the ``brotli`` package is installed, and gzip) the
first time it is asked for, and again only when it changes on disk. A response carries a strong
ETag of the file's bytes; a request whose ``If-None-Match`` matches gets 304 with no body.
"""

from __future__ import annotations

import gzip
import hashlib
import mimetypes
import threading
from dataclasses import dataclass
from pathlib import Path

from fastapi import Request, Response

try:  # brotli is a dependency; without it gzip alone is offered
    import brotli  # type: ignore[import-untyped]
except ImportError:  # pragma: no cover
    brotli = None

#: files smaller than this are sent as they are
MIN_COMPRESS = 512
TYPES = {
    ".js": "text/javascript; charset=utf-8",
    ".mjs": "text/javascript; charset=utf-8",
    ".css": "text/css; charset=utf-8",
    ".html": "text/html; charset=utf-8",
    ".svg": "image/svg+xml",
    ".json": "application/json",
    ".ts": "text/plain; charset=utf-8",
    ".png": "image/png",
}
COMPRESSIBLE = {".js", ".mjs", ".css", ".html", ".svg", ".json", ".ts"}


@dataclass(frozen=True)
class Asset:
    stamp: tuple[int, int]  # (mtime_ns, size) of the file these bytes were read at
    media_type: str
    etag: str
    identity: bytes
    encoded: dict[str, bytes]  # content coding -> body


def _load(path: Path, stamp: tuple[int, int], rewrite: tuple[tuple[bytes, bytes], ...] = ()) -> Asset:
    body = path.read_bytes()
    for old, new in rewrite:
        body = body.replace(old, new)
    suffix = path.suffix.lower()
    media = TYPES.get(suffix) or mimetypes.guess_type(path.name)[0] or "application/octet-stream"
    encoded: dict[str, bytes] = {}
    if suffix in COMPRESSIBLE and len(body) >= MIN_COMPRESS:
        encoded["gzip"] = gzip.compress(body, compresslevel=9, mtime=0)
        if brotli is not None:
            encoded["br"] = brotli.compress(body, quality=9)
    return Asset(stamp, media, f'"{hashlib.sha256(body).hexdigest()[:32]}"', body, encoded)


class Assets:
    """The compressed files, by path (thread-safe; one load per file and change)."""

    def __init__(self) -> None:
        self._cache: dict[Path, Asset] = {}
        self._lock = threading.Lock()

    def get(self, path: Path, rewrite: tuple[tuple[bytes, bytes], ...] = ()) -> Asset:
        """The file's asset; ``rewrite``: (old, new) byte strings replaced in it (once, when loaded)."""
        st = path.stat()
        stamp = (st.st_mtime_ns, st.st_size)
        asset = self._cache.get(path)
        if asset is None or asset.stamp != stamp:
            with self._lock:
                asset = self._cache.get(path)
                if asset is None or asset.stamp != stamp:
                    asset = self._cache[path] = _load(path, stamp, rewrite)
        return asset

    def response(
        self, request: Request, path: Path, cache_control: str, rewrite: tuple[tuple[bytes, bytes], ...] = ()
    ) -> Response:
        asset = self.get(path, rewrite)
        headers = {"ETag": asset.etag, "Cache-Control": cache_control, "Vary": "Accept-Encoding"}
        if _matches(request.headers.get("if-none-match"), asset.etag):
            return Response(status_code=304, headers=headers)
        coding = _choose(request.headers.get("accept-encoding", ""), asset.encoded)
        if coding is None:
            return Response(asset.identity, media_type=asset.media_type, headers=headers)
        return Response(
            asset.encoded[coding], media_type=asset.media_type, headers={**headers, "Content-Encoding": coding}
        )


def _matches(if_none_match: str | None, etag: str) -> bool:
    if not if_none_match:
        return False
    tags = [t.strip().removeprefix("W/") for t in if_none_match.split(",")]
    return "*" in tags or etag in tags


def _choose(accept: str, available: dict[str, bytes]) -> str | None:
    """The best coding the client accepts (q > 0): brotli before gzip."""
    accepted = {}
    for part in accept.split(","):
        name, _, params = part.strip().partition(";")
        q = 1.0
        if params.strip().startswith("q="):
            try:
                q = float(params.strip()[2:])
            except ValueError:
                q = 0.0
        accepted[name.strip().lower()] = q
    for coding in ("br", "gzip"):
        if coding in available and accepted.get(coding, accepted.get("*", 0.0)) > 0:
            return coding
    return None
