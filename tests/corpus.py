"""The real-log corpus as versioned test data: ``tests/data/corpus.txt`` names each log, its
SHA-256 and the public URL it was published at; :func:`fetch` returns a log's local path.

Where a log comes from, first that works:

1. ``$SINSNAV_TEST_DATA/<name>``: a folder holding the corpus (CI and the development machines
   point it at their copy). The file's SHA-256 must match the registry: a different file is an
   error, never a skip.
2. pooch's cache (``$SINSNAV_TEST_CACHE``, default the user cache folder ``sinsnav-test-data``),
   downloaded there from the registry's URL when missing, unless ``SINSNAV_TEST_DOWNLOAD=0``.
   Downloads time out after :data:`TIMEOUT_S`; after one failed download no other is tried in
   the same run (offline, every corpus test skips at once instead of waiting on each).

Nothing here is part of sinsnav: the package never needs the corpus.
"""

from __future__ import annotations

import functools
import hashlib
import os
from pathlib import Path

REGISTRY = Path(__file__).resolve().parent / "data" / "corpus.txt"
TIMEOUT_S = 15.0
HOW_TO = "set SINSNAV_TEST_DATA to a folder of the logs in tests/data/corpus.txt"


class Unavailable(Exception):
    """The log cannot be had here (no folder, not downloadable); the message says why."""


class Corrupt(Exception):
    """A file is there under the log's name but is not the registered log."""


@functools.cache
def registry() -> dict[str, tuple[str, str]]:
    """name -> (sha256 hex, url), in the order of the registry file."""
    out: dict[str, tuple[str, str]] = {}
    for n, line in enumerate(REGISTRY.read_text().splitlines(), 1):
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        try:
            name, digest, url = line.split()
            algo, hexdigest = digest.split(":")
        except ValueError:
            raise ValueError(f"{REGISTRY}:{n}: expected 'NAME sha256:HEX URL': {line!r}") from None
        if algo != "sha256" or len(hexdigest) != 64:
            raise ValueError(f"{REGISTRY}:{n}: not a sha256 digest: {digest!r}")
        out[name] = (hexdigest, url)
    return out


def names(folder: str = "", suffixes: tuple[str, ...] = ()) -> list[str]:
    """The registered logs under ``folder/`` (all with ""), optionally by suffix (lower case)."""
    return sorted(
        n
        for n in registry()
        if n.startswith(folder.rstrip("/") + "/" if folder else "")
        and (not suffixes or Path(n).suffix.lower() in suffixes)
    )


@functools.cache
def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with path.open("rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


_download_failed: list[str] = []  # the first failure's cause: no more tries in this run


def fetch(name: str) -> Path:
    """The local path of the registered log ``name``; :class:`Unavailable` or :class:`Corrupt`."""
    if name not in registry():
        raise KeyError(f"{name!r} is not in {REGISTRY}")
    digest, url = registry()[name]
    folder = os.environ.get("SINSNAV_TEST_DATA")
    if folder:
        path = Path(folder).expanduser().resolve() / name
        if path.is_file():
            if _sha256(path) != digest:
                raise Corrupt(
                    f"{path}: SHA-256 {_sha256(path)} is not the registered {digest} "
                    f"({REGISTRY.name}); the corpus folder holds another file"
                )
            return path
    where = f"not in SINSNAV_TEST_DATA={folder}" if folder else "SINSNAV_TEST_DATA not set"
    if os.environ.get("SINSNAV_TEST_DOWNLOAD", "1") == "0":
        raise Unavailable(f"{where}, SINSNAV_TEST_DOWNLOAD=0")
    if _download_failed:
        raise Unavailable(f"{where}, download failed: {_download_failed[0]}")
    try:
        import pooch
    except ImportError:
        raise Unavailable(f"{where}, pooch not installed") from None
    cache = Path(os.environ.get("SINSNAV_TEST_CACHE") or pooch.os_cache("sinsnav-test-data"))
    try:
        got = pooch.retrieve(
            url,
            known_hash=f"sha256:{digest}",
            fname=name.replace("/", "--"),
            path=cache,
            progressbar=False,
            downloader=pooch.HTTPDownloader(timeout=TIMEOUT_S),
        )
    except ValueError as err:  # pooch: the download's hash is not the registered one
        raise Corrupt(f"{url}: {err}") from None
    except Exception as err:  # the network, in all its forms (requests' errors, OSError)
        _download_failed.append(type(err).__name__)
        raise Unavailable(f"{where}, download failed: {type(err).__name__}") from None
    return Path(got)
