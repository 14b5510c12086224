"""The corpus machinery itself (tests/corpus.py, the real_log fixture): the registry's form, the
folder given by SINSNAV_TEST_DATA with its SHA-256 check, the skip that says how to get the
corpus, and SINSNAV_REQUIRE_CORPUS turning that skip into a failure. Runs without the corpus:
a small registry of its own stands in for the real one."""

from __future__ import annotations

import hashlib
import re
from collections.abc import Iterator
from pathlib import Path

import corpus
import pytest
from conftest import real_log_path


def test_registry_names_every_log_once_with_its_digest_and_source() -> None:
    reg = corpus.registry()
    lines = [ln for ln in corpus.REGISTRY.read_text().splitlines() if ln and ln[0] != "#"]
    assert len(reg) == len(lines) == 13  # no name twice
    for name, (digest, url) in reg.items():
        assert name.split("/")[0] in ("ardupilot", "px4", "rosbag1"), name
        assert re.fullmatch(r"[0-9a-f]{64}", digest), name
        assert re.fullmatch(
            r"https://raw\.githubusercontent\.com/[\w.-]+/[\w.-]+/[0-9a-f]{8,40}/\S+", url
        ), url
    assert corpus.names("px4", (".ulg",)) == sorted(n for n in reg if n.startswith("px4/"))
    assert len(corpus.names("ardupilot", (".bin",))) == 6


@pytest.fixture
def small(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Iterator[Path]:
    """A registry of one log, ``a/x.bin``, and a corpus folder holding it."""
    data = b"not a real log, but registered"
    (tmp_path / "corpus" / "a").mkdir(parents=True)
    (tmp_path / "corpus" / "a" / "x.bin").write_bytes(data)
    reg = tmp_path / "corpus.txt"
    reg.write_text(
        f"# test\na/x.bin sha256:{hashlib.sha256(data).hexdigest()} https://example.invalid/x.bin\n"
    )
    monkeypatch.setattr(corpus, "REGISTRY", reg)
    corpus.registry.cache_clear()
    corpus._sha256.cache_clear()
    monkeypatch.delenv("SINSNAV_REQUIRE_CORPUS", raising=False)
    yield tmp_path / "corpus"
    corpus.registry.cache_clear()
    corpus._sha256.cache_clear()


def test_folder_log_is_returned_after_its_digest_is_checked(small, monkeypatch) -> None:
    monkeypatch.setenv("SINSNAV_TEST_DATA", str(small))
    assert real_log_path("a/x.bin") == (small / "a" / "x.bin").resolve()
    with pytest.raises(KeyError, match="not in"):
        corpus.fetch("a/unregistered.bin")
    (small / "a" / "x.bin").write_bytes(b"another file under the same name")
    corpus._sha256.cache_clear()
    with pytest.raises(corpus.Corrupt, match=r"SHA-256 .* is not the registered"):
        corpus.fetch("a/x.bin")
    with pytest.raises(pytest.fail.Exception, match="is not the registered"):
        real_log_path("a/x.bin")  # a wrong file fails, never skips


def test_missing_corpus_skips_with_one_line_or_fails_when_required(
    small, tmp_path, monkeypatch
) -> None:
    monkeypatch.setenv("SINSNAV_TEST_DATA", str(tmp_path / "empty"))
    monkeypatch.setenv("SINSNAV_TEST_DOWNLOAD", "0")
    with pytest.raises(pytest.skip.Exception) as skip:
        real_log_path("a/x.bin")
    msg = str(skip.value)
    assert "\n" not in msg and "set SINSNAV_TEST_DATA" in msg and "SINSNAV_TEST_DOWNLOAD=0" in msg
    monkeypatch.setenv("SINSNAV_REQUIRE_CORPUS", "1")
    with pytest.raises(pytest.fail.Exception, match=r"a/x\.bin: no real-log corpus"):
        real_log_path("a/x.bin")


def test_a_failed_download_is_not_retried_for_every_log(small, monkeypatch) -> None:
    pooch = pytest.importorskip("pooch")
    monkeypatch.delenv("SINSNAV_TEST_DATA", raising=False)
    monkeypatch.setenv("SINSNAV_TEST_DOWNLOAD", "1")
    monkeypatch.setenv("SINSNAV_TEST_CACHE", str(small.parent / "cache"))
    monkeypatch.setattr(corpus, "_download_failed", [])
    calls = []

    def retrieve(url, **kw):
        calls.append(url)
        raise ConnectionError(f"{url}: offline")

    monkeypatch.setattr(pooch, "retrieve", retrieve)
    for _ in range(3):
        with pytest.raises(corpus.Unavailable, match="download failed: ConnectionError"):
            corpus.fetch("a/x.bin")
    assert calls == ["https://example.invalid/x.bin"]
