"""The official Foxglove JSON Schemas, from the ``@foxglove/schemas`` npm package, and a check
of a folder's MCAP files against them with an independent reader (the ``mcap`` package).

The package is fetched once with ``npm pack`` into ``.cache/`` (as ``tb data fetch`` fetches
the character data), pinned by version and SHA-1; without npm (or the registry) the tests that
need it are skipped, saying why. The package ships its schemas in
``dist/jsonschema/index.js`` as ``exports.<Name> = <JSON object>;`` — read as JSON, no
JavaScript is run.
"""

from __future__ import annotations

import hashlib
import json
import re
import shutil
import subprocess
import tarfile
import tempfile
from collections import Counter
from functools import cache
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE, VERSION = "@foxglove/schemas", "2.1.0"
SHA1 = "0d489800ae6478c453e4718b3dec552bcb608995"  # npm view @foxglove/schemas@2.1.0 dist.shasum
TARBALL = ROOT / ".cache" / f"foxglove-schemas-{VERSION}.tgz"


def _sha1(path: Path) -> str:
    return hashlib.sha1(path.read_bytes()).hexdigest()


def _fetch() -> Path:
    if TARBALL.is_file() and _sha1(TARBALL) == SHA1:
        return TARBALL
    npm = shutil.which("npm")
    if npm is None:
        pytest.skip(f"npm not found: cannot fetch {PACKAGE}@{VERSION} to check the Foxglove "
                    "schemas against")
    TARBALL.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=TARBALL.parent) as tmp:
        proc = subprocess.run([npm, "pack", f"{PACKAGE}@{VERSION}", "--silent",
                               "--pack-destination", tmp], capture_output=True, text=True,
                              timeout=300, check=False)
        got = Path(tmp) / TARBALL.name
        if proc.returncode != 0 or not got.is_file():
            pytest.skip(f"`npm pack {PACKAGE}@{VERSION}` failed ({proc.stderr.strip()[-200:]}):"
                        " no registry to fetch the official Foxglove schemas from")
        assert _sha1(got) == SHA1, f"{PACKAGE}@{VERSION}: the registry served another file"
        got.replace(TARBALL)
    return TARBALL


@cache
def official_schemas() -> dict[str, dict]:
    """Every schema of the package by its title (``foxglove.SceneUpdate`` …)."""
    with tarfile.open(_fetch()) as tar:
        src = tar.extractfile("package/dist/jsonschema/index.js").read().decode("utf-8")
    found = re.findall(r"^exports\.(\w+) = (\{.*?^\});$", src, re.M | re.S)
    schemas = {}
    for _, body in found:
        doc = json.loads(body)
        schemas[doc["title"]] = doc
    assert "foxglove.SceneUpdate" in schemas, "the package layout changed"
    return schemas


def check_foxglove_messages(folder: Path) -> Counter:
    """Read every MCAP file of ``folder`` with the ``mcap`` package's reader: every schema named
    ``foxglove.*`` must equal the official one, and every message on it must validate against
    it. Returns the number of messages checked per schema."""
    import jsonschema
    from mcap.reader import make_reader

    official = official_schemas()
    validators = {}
    seen: Counter = Counter()
    for path in sorted(folder.glob("*.mcap")):
        with open(path, "rb") as f:
            reader = make_reader(f)
            for schema in reader.get_summary().schemas.values():
                if schema.name.startswith("foxglove."):
                    assert schema.encoding == "jsonschema", (path.name, schema.name)
                    assert json.loads(schema.data) == official[schema.name], (path.name,
                                                                              schema.name)
            for schema, _channel, message in reader.iter_messages():
                if not schema.name.startswith("foxglove."):
                    continue
                if schema.name not in validators:
                    cls = jsonschema.validators.validator_for(official[schema.name])
                    validators[schema.name] = cls(official[schema.name])
                errors = list(validators[schema.name].iter_errors(json.loads(message.data)))
                assert not errors, (path.name, schema.name, [e.message for e in errors[:3]])
                seen[schema.name] += 1
    return seen
