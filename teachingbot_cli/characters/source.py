"""Where stroke data comes from: the ``hanzi-writer-data`` npm package, or Make Me a Hanzi.

The data (Make Me a Hanzi, derived from Arphic's fonts; Arphic Public License) is never
committed whole: ``tb data fetch`` runs ``npm pack hanzi-writer-data@2.0.1`` into the cache,
checks its SHA-1, and ``package/<char>.json`` is read straight from the tarball. A user can
instead point at an existing tarball, a Make Me a Hanzi ``graphics.txt`` or a folder of
``<char>.json`` files with ``--data`` or ``$TB_CHARACTER_DATA``.

Frame of the data: a 1024-unit em square, y up, baseline offset so that pixel coordinates of
an ``S``-pixel image are ``(x·S/1024, (900 − y)·S/1024)``.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import subprocess
import tarfile
import tempfile
import time
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Protocol

import numpy as np

from teachingbot_cli.errors import DataError
from teachingbot_cli.paths import cache_dir

PACKAGE = "hanzi-writer-data"
VERSION = "2.0.1"
TARBALL_NAME = f"{PACKAGE}-{VERSION}.tgz"
TARBALL_SHA1 = "09ce12eb1c47d86aeb33313e622f17ba5cbac1ad"
ENV_VAR = "TB_CHARACTER_DATA"
HOW_TO_GET = (
    f"run `tb data fetch` (needs npm), or point --data / ${ENV_VAR} at a {TARBALL_NAME}, "
    "a Make Me a Hanzi graphics.txt or a folder of <char>.json files"
)


@dataclass(frozen=True)
class CharacterData:
    """One character as the data gives it (data frame: 1024 units, y up).

    ``strokes`` are SVG outline paths in stroke order; ``medians`` the directed centre line of
    each stroke, an (n, 2) array from the stroke's start to its end.
    """

    char: str
    strokes: tuple[str, ...]
    medians: tuple[np.ndarray, ...]

    @property
    def n_strokes(self) -> int:
        return len(self.strokes)

    @classmethod
    def from_json(cls, char: str, doc: dict, origin: str) -> CharacterData:
        try:
            strokes = tuple(str(s) for s in doc["strokes"])
            medians = tuple(np.asarray(m, dtype=float).reshape(-1, 2) for m in doc["medians"])
        except (KeyError, TypeError, ValueError) as e:
            raise DataError(f"{origin}: character {char!r} is malformed ({e})") from None
        if not strokes or len(strokes) != len(medians):
            raise DataError(f"{origin}: character {char!r} has {len(strokes)} strokes "
                            f"but {len(medians)} medians")
        return cls(char, strokes, medians)


class CharacterSource(Protocol):
    """Anything that can hand out :class:`CharacterData` by character."""

    description: str

    def get(self, char: str) -> CharacterData: ...

    def characters(self) -> list[str]: ...


def _unknown(char: str, where: str) -> DataError:
    return DataError(f"character {char!r} is not in {where}: check the spelling, or use a "
                     "character of the data (GB2312 is covered)")


class TarballSource:
    """``package/<char>.json`` members of the hanzi-writer-data npm tarball.

    A gzip stream cannot be seeked, so finding one member means decompressing the archive up to
    it (~2 s for the 9,574 characters). The members are therefore indexed once into an
    *index pack* in the cache (:func:`index_paths`): each member compressed on its own and
    concatenated, plus a table of (offset, length) per character. Both files are named by
    the archive's SHA-1, so a different archive never reads another's index, and written
    atomically, so concurrent sessions may build it at the same time. An unwritable cache only
    costs the speed-up.
    """

    def __init__(self, path: str | os.PathLike[str], verify: bool = True,
                 index_dir: str | os.PathLike[str] | None = None):
        self.path = Path(path)
        if not self.path.is_file():
            raise DataError(f"character data {self.path} not found: {HOW_TO_GET}")
        self._digest: str | None = None
        self._index_dir = Path(index_dir) if index_dir is not None else None
        if verify:
            digest = self.digest
            if digest != TARBALL_SHA1:
                raise DataError(
                    f"{self.path} has SHA-1 {digest}, expected {TARBALL_SHA1} for "
                    f"{PACKAGE} {VERSION}: delete it and run `tb data fetch` again"
                )
        self.description = f"{PACKAGE} {VERSION} ({self.path.name})"

    @property
    def digest(self) -> str:
        if self._digest is None:
            self._digest = remembered_sha1(self.path, self._index_dir)
        return self._digest

    def _scan(self) -> dict[str, bytes]:
        """Every single-character member, decompressed (the slow path: reads the archive)."""
        out: dict[str, bytes] = {}
        try:
            with tarfile.open(self.path, "r:gz") as tar:
                for m in tar:
                    name = m.name
                    if m.isfile() and name.startswith("package/") and name.endswith(".json"):
                        stem = name[len("package/"):-len(".json")]
                        if len(stem) == 1:
                            f = tar.extractfile(m)
                            if f is not None:
                                out[stem] = f.read()
        except (tarfile.TarError, OSError, EOFError) as e:
            raise DataError(f"{self.path}: not a readable npm tarball ({e}): {HOW_TO_GET}") from None
        return out

    @cached_property
    def _index(self) -> _IndexPack | dict[str, bytes]:
        pack_path, table_path = index_paths(self.digest, self._index_dir)
        pack = _IndexPack.open(pack_path, table_path)
        if pack is not None:
            return pack
        members = self._scan()
        return _IndexPack.write(members, pack_path, table_path) or members

    def _raw(self, char: str) -> bytes | None:
        index = self._index
        if isinstance(index, dict):
            return index.get(char)
        try:
            return index.read(char)
        except _DamagedIndex:  # rebuilt from the archive
            members = self._scan()
            self.__dict__["_index"] = _IndexPack.write(members, index.pack, index.table_path) \
                or members
            return members.get(char)

    def get(self, char: str) -> CharacterData:
        raw = self._raw(char)
        if raw is None:
            raise _unknown(char, self.description)
        return CharacterData.from_json(char, json.loads(raw), f"{self.path}:{char}.json")

    def characters(self) -> list[str]:
        index = self._index
        return sorted(index) if isinstance(index, dict) else index.table


INDEX_FORMAT = 2


def index_paths(digest: str, folder: Path | None = None) -> tuple[Path, Path]:
    """The index pack of the archive with SHA-1 ``digest``: (pack, table) in the cache."""
    folder = folder if folder is not None else cache_dir() / "index"
    stem = f"{PACKAGE}-{VERSION}-{digest}.v{INDEX_FORMAT}"
    return folder / f"{stem}.pack", folder / f"{stem}.npy"


@dataclass(frozen=True)
class _IndexPack:
    """Members compressed one by one (zlib) into a pack, and a table of them: an int64 array
    whose first row is (format, the pack's size, members) and each further row a member's
    (code point, offset, length), sorted by code point — read in a fraction of a millisecond,
    where parsing a table of the 9,574 members as JSON took ten."""

    pack: Path
    table_path: Path
    codes: np.ndarray
    spans: np.ndarray

    @classmethod
    def open(cls, pack: Path, table_path: Path) -> _IndexPack | None:
        try:
            rows = np.load(table_path, allow_pickle=False)
            size = pack.stat().st_size
        except (OSError, ValueError, EOFError):
            return None
        if (rows.dtype != np.int64 or rows.ndim != 2 or rows.shape[1] != 3 or len(rows) < 1
                or tuple(rows[0]) != (INDEX_FORMAT, size, len(rows) - 1)):
            return None  # stale or half-written: rebuilt
        return cls(pack, table_path, rows[1:, 0], rows[1:, 1:])

    @classmethod
    def write(cls, members: dict[str, bytes], pack: Path, table_path: Path) -> _IndexPack | None:
        import io
        import zlib

        chars = sorted(members, key=ord)
        rows = np.zeros((len(chars) + 1, 3), dtype=np.int64)
        chunks = []
        offset = 0
        for k, char in enumerate(chars, start=1):
            blob = zlib.compress(members[char], 6)
            rows[k] = (ord(char), offset, len(blob))
            chunks.append(blob)
            offset += len(blob)
        rows[0] = (INDEX_FORMAT, offset, len(chars))
        table = io.BytesIO()
        np.save(table, rows, allow_pickle=False)
        tmp = None
        try:
            pack.parent.mkdir(parents=True, exist_ok=True)
            for target, payload in ((pack, b"".join(chunks)), (table_path, table.getvalue())):
                fd, tmp = tempfile.mkstemp(dir=pack.parent, prefix=target.name, suffix=".tmp")
                with os.fdopen(fd, "wb") as f:
                    f.write(payload)
                os.chmod(tmp, 0o644)
                os.replace(tmp, target)
                tmp = None
        except OSError:
            if tmp is not None:
                Path(tmp).unlink(missing_ok=True)
            return None
        return cls(pack, table_path, rows[1:, 0], rows[1:, 1:])

    @property
    def table(self) -> list[str]:
        """The members' characters, in code point order."""
        return [chr(c) for c in self.codes.tolist()]

    def read(self, char: str) -> bytes | None:
        import zlib

        if len(char) != 1:
            return None
        code = ord(char)
        k = int(np.searchsorted(self.codes, code))
        if k == len(self.codes) or int(self.codes[k]) != code:
            return None
        offset, length = (int(x) for x in self.spans[k])
        try:
            with self.pack.open("rb") as f:
                f.seek(offset)
                return zlib.decompress(f.read(length))
        except (OSError, zlib.error):
            raise _DamagedIndex(self.pack) from None


class _DamagedIndex(Exception):
    """The index pack cannot be read back (truncated, overwritten): it is rebuilt."""


class GraphicsTxtSource:
    """Make Me a Hanzi's ``graphics.txt``: one JSON object per line with ``character``."""

    def __init__(self, path: str | os.PathLike[str]):
        self.path = Path(path)
        self.description = f"Make Me a Hanzi graphics.txt ({self.path})"

    @cached_property
    def _lines(self) -> dict[str, dict]:
        out: dict[str, dict] = {}
        try:
            with self.path.open(encoding="utf-8") as f:
                for lineno, line in enumerate(f, 1):
                    if not line.strip():
                        continue
                    try:
                        doc = json.loads(line)
                        out[doc["character"]] = doc
                    except (json.JSONDecodeError, KeyError, TypeError):
                        raise DataError(f"{self.path}:{lineno}: not a graphics.txt line "
                                        "(expected JSON with 'character', 'strokes', 'medians')"
                                        ) from None
        except (OSError, UnicodeDecodeError) as e:
            raise DataError(f"{self.path}: cannot be read ({e})") from None
        return out

    def get(self, char: str) -> CharacterData:
        doc = self._lines.get(char)
        if doc is None:
            raise _unknown(char, self.description)
        return CharacterData.from_json(char, doc, str(self.path))

    def characters(self) -> list[str]:
        return sorted(self._lines)


class DirectorySource:
    """A folder of ``<char>.json`` files (the test fixture, an unpacked package)."""

    def __init__(self, path: str | os.PathLike[str]):
        self.path = Path(path)
        self.description = f"character folder {self.path}"

    def get(self, char: str) -> CharacterData:
        f = self.path / f"{char}.json"
        if len(char) != 1 or not f.is_file():
            raise _unknown(char, self.description)
        try:
            doc = json.loads(f.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
            raise DataError(f"{f}: not a character JSON file ({e})") from None
        return CharacterData.from_json(char, doc, str(f))

    def characters(self) -> list[str]:
        return sorted(p.stem for p in self.path.glob("*.json") if len(p.stem) == 1)


def cached_tarball() -> Path:
    return cache_dir() / TARBALL_NAME


_OPENED: dict[tuple[str, int, int], CharacterSource] = {}


def open_source(spec: str | os.PathLike[str] | None = None) -> CharacterSource:
    """The character data: ``spec``, else ``$TB_CHARACTER_DATA``, else the fetched tarball.

    A file source is opened once per process and shared (reading the tarball's index takes
    most of a second; every session, learner and command of a process uses the same data).
    """
    if spec is None:
        spec = os.environ.get(ENV_VAR) or None
    if spec is None:
        path = cached_tarball()
        if not path.is_file():
            raise DataError(f"character data not found: {HOW_TO_GET}")
    else:
        path = Path(spec)
        if path.is_dir():
            return DirectorySource(path)
        if not path.is_file():
            raise DataError(f"character data {path} not found: {HOW_TO_GET}")
    st = path.stat()
    key = (str(path.resolve()), st.st_size, st.st_mtime_ns)
    if key not in _OPENED:
        tarball = spec is None or path.name.endswith((".tgz", ".tar.gz"))
        _OPENED[key] = TarballSource(path) if tarball else GraphicsTxtSource(path)
    return _OPENED[key]


def sha1_of(path: Path) -> str:
    h = hashlib.sha1()
    with path.open("rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _file_identity(st: os.stat_result) -> list[int]:
    return [st.st_size, st.st_mtime_ns, st.st_ctime_ns, st.st_ino, st.st_dev]


# A file changed less than this long ago is hashed but not remembered: file times are coarse
# (a clock tick), so a change right after the stamp could leave every identity field as it was.
_RACY_NS = 2_000_000_000


def remembered_sha1(path: Path, folder: Path | None = None) -> str:
    """:func:`sha1_of` ``path``, remembered in the index folder next to the file's size, times,
    inode and device: while none of them changed the file is not read again (hashing the
    13 MB archive was a fortieth of a second of every command that reads a character). Any
    change to the file — rewritten, replaced, touched — changes its ctime, so it is hashed
    anew; a file changed in the last ``_RACY_NS`` is not remembered yet. An unwritable cache
    only costs the speed-up."""
    folder = folder if folder is not None else cache_dir() / "index"
    stamp = folder / f"{path.name}.sha1.json"
    st = path.stat()
    identity = _file_identity(st)
    try:
        doc = json.loads(stamp.read_text())
        if isinstance(doc, dict) and doc.get("identity") == identity and \
                isinstance(doc.get("sha1"), str):
            return doc["sha1"]
    except (OSError, ValueError):
        pass
    digest = sha1_of(path)
    if time.time_ns() - max(st.st_mtime_ns, st.st_ctime_ns) < _RACY_NS:
        return digest
    from teachingbot_cli.config import atomic_write_text

    try:
        atomic_write_text(stamp, json.dumps(
            {"file": str(path.resolve()), "identity": identity, "sha1": digest}))
    except OSError:
        pass
    return digest


def fetch(dest_dir: Path | None = None, force: bool = False, npm: str = "npm") -> Path:
    """``npm pack`` the data into ``dest_dir`` (the cache) and check its SHA-1."""
    dest_dir = Path(dest_dir) if dest_dir is not None else cache_dir()
    dest = dest_dir / TARBALL_NAME
    if dest.is_file() and not force:
        if sha1_of(dest) == TARBALL_SHA1:
            return dest
        dest.unlink()
    exe = shutil.which(npm)
    if exe is None:
        raise DataError(f"npm not found: install Node.js and npm, or download {TARBALL_NAME} "
                        f"yourself and set ${ENV_VAR} to it")
    dest_dir.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=dest_dir) as tmp:
        proc = subprocess.run(
            [exe, "pack", f"{PACKAGE}@{VERSION}", "--silent", "--pack-destination", tmp],
            capture_output=True, text=True, check=False,
        )
        got = Path(tmp) / TARBALL_NAME
        if proc.returncode != 0 or not got.is_file():
            last = (proc.stderr.strip().splitlines() or ["no output"])[-1]
            raise DataError(f"`npm pack {PACKAGE}@{VERSION}` failed ({last}): check the "
                            f"network or npm registry, or set ${ENV_VAR} to a copy")
        digest = sha1_of(got)
        if digest != TARBALL_SHA1:
            raise DataError(f"downloaded {TARBALL_NAME} has SHA-1 {digest}, expected "
                            f"{TARBALL_SHA1}: the registry served a different file; not used")
        os.replace(got, dest)
    return dest
