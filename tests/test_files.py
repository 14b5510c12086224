"""sinsnav.files: atomic writes that hash what they write, a file's hash on a second thread."""

from __future__ import annotations

import hashlib

import pytest

from sinsnav.files import BackgroundHash, atomic_write, file_sha256


@pytest.mark.parametrize(
    "data",
    ["text, ü", b"\x00bytes\xff", [b"block one,", b"", bytearray(b"block two"), b"x" * 70000]],
    ids=["str", "bytes", "blocks"],
)
def test_atomic_write_digest_is_the_written_files_hash(tmp_path, data):
    p = tmp_path / "out.csv"
    sha = atomic_write(p, data, digest=True)
    assert sha == file_sha256(p) == hashlib.sha256(p.read_bytes()).hexdigest()
    assert atomic_write(p, data) is None  # not asked: no hashing


def test_background_hash_matches_and_raises_what_hashing_raised(tmp_path):
    p = tmp_path / "log.bin"
    p.write_bytes(bytes(range(256)) * 20000)
    assert BackgroundHash(p).result() == file_sha256(p)
    bag = tmp_path / "bag"  # a folder (a ROS 2 bag): its files in name order
    bag.mkdir()
    (bag / "a.db3").write_bytes(b"a")
    (bag / "metadata.yaml").write_bytes(b"m")
    assert BackgroundHash(bag).result() == file_sha256(bag)
    with pytest.raises(FileNotFoundError):
        BackgroundHash(tmp_path / "gone.bin").result()
