"""Where the character data comes from: tarball, graphics.txt, folder; and what goes wrong."""

from __future__ import annotations

import io
import json
import tarfile
import time

import pytest

from teachingbot_cli.characters import source
from teachingbot_cli.errors import DataError
from tests.conftest import FIXTURE_DATA, assert_one_line_error


def _tarball(path, chars):
    with tarfile.open(path, "w:gz") as tar:
        for c in chars:
            data = (FIXTURE_DATA / f"{c}.json").read_bytes()
            info = tarfile.TarInfo(f"package/{c}.json")
            info.size = len(data)
            tar.addfile(info, io.BytesIO(data))
    return path


def test_fixture_matches_the_package_files_verbatim(char_source):
    doc = json.loads((FIXTURE_DATA / "木.json").read_text(encoding="utf-8"))
    got = char_source.get("木")
    assert got.strokes == tuple(doc["strokes"])
    assert len(got.medians) == 4 and got.medians[0].shape[1] == 2
    assert (FIXTURE_DATA / "ARPHICPL.TXT").read_text(encoding="latin-1").startswith("ARPHIC PUBLIC")


def test_tarball_and_graphics_txt_give_the_same_character(tmp_path, char_source):
    tgz = _tarball(tmp_path / "hanzi-writer-data-2.0.1.tgz", ["木", "口"])
    from_tar = source.TarballSource(tgz, verify=False).get("木")
    doc = json.loads((FIXTURE_DATA / "木.json").read_text(encoding="utf-8"))
    g = tmp_path / "graphics.txt"
    g.write_text(json.dumps({"character": "木", **doc}, ensure_ascii=False) + "\n", encoding="utf-8")
    from_txt = source.open_source(g).get("木")
    assert from_tar.strokes == from_txt.strokes == char_source.get("木").strokes
    assert source.TarballSource(tgz, verify=False).characters() == ["口", "木"]


def test_a_tarball_with_the_wrong_hash_is_refused(tmp_path):
    tgz = _tarball(tmp_path / "hanzi-writer-data-2.0.1.tgz", ["木"])
    with pytest.raises(DataError, match="SHA-1") as e:
        source.TarballSource(tgz)
    assert "\n" not in str(e.value) and "tb data fetch" in str(e.value)


def test_fetch_without_npm_says_what_to_do(tmp_path):
    with pytest.raises(DataError, match="npm not found") as e:
        source.fetch(tmp_path, npm="npm-that-is-not-installed")
    assert source.ENV_VAR in str(e.value)


def test_absent_character_and_missing_data_are_one_line_errors(tb, tmp_path):
    res = tb("--data", str(tmp_path / "nowhere.tgz"), "data", "info")
    assert_one_line_error(res, "not found", "tb data fetch")
    bad = tmp_path / "graphics.txt"
    bad.write_text("this is not json\n", encoding="utf-8")
    res = tb("--data", str(bad), "characters", "show", "木", "--out", str(tmp_path / "x.png"))
    assert_one_line_error(res, "graphics.txt")
    res = tb("--data", str(FIXTURE_DATA), "characters", "show", "鿿", "--out",
             str(tmp_path / "x.png"))
    assert_one_line_error(res, "鿿")


def test_the_tarball_is_indexed_once_and_read_from_the_index(tmp_path, monkeypatch):
    tgz = _tarball(tmp_path / "hanzi-writer-data-2.0.1.tgz", ["木", "口", "十"])
    index = tmp_path / "index"
    first = source.TarballSource(tgz, verify=False, index_dir=index)
    assert first.get("木").strokes == source.DirectorySource(FIXTURE_DATA).get("木").strokes
    pack, table = source.index_paths(source.sha1_of(tgz), index)
    assert pack.is_file() and table.is_file()

    def no_scan(self):
        raise AssertionError("the archive was read again")

    monkeypatch.setattr(source.TarballSource, "_scan", no_scan)
    again = source.TarballSource(tgz, verify=False, index_dir=index)
    assert again.characters() == ["十", "口", "木"]
    assert again.get("口").n_strokes == 3
    with pytest.raises(DataError, match="犬"):
        again.get("犬")


def test_a_damaged_or_unwritable_index_falls_back_to_the_archive(tmp_path):
    tgz = _tarball(tmp_path / "hanzi-writer-data-2.0.1.tgz", ["木", "口"])
    index = tmp_path / "index"
    source.TarballSource(tgz, verify=False, index_dir=index).get("木")
    pack, _ = source.index_paths(source.sha1_of(tgz), index)
    size = pack.stat().st_size
    pack.write_bytes(b"\0" * size)  # same size, garbage: only reading it shows the damage
    assert source.TarballSource(tgz, verify=False, index_dir=index).get("木").n_strokes == 4
    assert source.TarballSource(tgz, verify=False, index_dir=index).get("口").n_strokes == 3
    blocked = tmp_path / "file-not-folder"
    blocked.write_text("x", encoding="utf-8")
    assert source.TarballSource(tgz, verify=False, index_dir=blocked / "sub").get("口").n_strokes == 3


def test_the_archives_digest_is_remembered_until_the_file_changes(tmp_path, monkeypatch):
    """The archive is hashed once (its check is not paid on every command), and again as soon
    as it is rewritten or damaged in place — also at the same size; a file changed moments ago
    is not remembered (file times are coarse); a damaged stamp or an unwritable cache only
    costs the hashing."""
    monkeypatch.setattr(source, "_RACY_NS", 20_000_000)  # 20 ms instead of 2 s
    tgz = _tarball(tmp_path / "hanzi-writer-data-2.0.1.tgz", ["木", "口"])
    index = tmp_path / "index"
    hashed = []
    real = source.sha1_of
    monkeypatch.setattr(source, "sha1_of", lambda p: hashed.append(p) or real(p))

    def damage():
        data = bytearray(tgz.read_bytes())
        data[-1] ^= 0xFF  # in place, same size, same inode
        tgz.write_bytes(bytes(data))

    assert source.remembered_sha1(tgz, index) == real(tgz)  # just written: not remembered
    assert len(hashed) == 1
    time.sleep(0.05)
    want = real(tgz)
    assert source.remembered_sha1(tgz, index) == want
    assert source.remembered_sha1(tgz, index) == want
    assert len(hashed) == 2
    damage()
    assert source.remembered_sha1(tgz, index) == real(tgz) != want
    assert len(hashed) == 3
    time.sleep(0.05)
    (index / f"{tgz.name}.sha1.json").write_text("{not json", encoding="utf-8")
    assert source.remembered_sha1(tgz, index) == real(tgz)
    assert source.remembered_sha1(tgz, index) == real(tgz)
    assert len(hashed) == 4
    blocked = tmp_path / "file-not-folder"
    blocked.write_text("x", encoding="utf-8")
    assert source.remembered_sha1(tgz, blocked / "sub") == real(tgz)  # unwritable: still right


def test_a_tampered_archive_is_refused_after_a_verified_open(tmp_path, monkeypatch):
    monkeypatch.setattr(source, "_RACY_NS", 20_000_000)
    tgz = _tarball(tmp_path / "hanzi-writer-data-2.0.1.tgz", ["木", "口"])
    index = tmp_path / "index"
    time.sleep(0.05)
    monkeypatch.setattr(source, "TARBALL_SHA1", source.sha1_of(tgz))
    assert source.TarballSource(tgz, index_dir=index).get("木").n_strokes == 4
    assert (index / f"{tgz.name}.sha1.json").is_file()
    data = bytearray(tgz.read_bytes())
    data[-1] ^= 0xFF
    tgz.write_bytes(bytes(data))
    with pytest.raises(DataError, match="SHA-1"):
        source.TarballSource(tgz, index_dir=index)
