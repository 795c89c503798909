"""Participant files: who writes, pseudonymously.

One TOML file per participant (``participants/P0-1.toml``)::

    id = "P0-1"            # pseudonymous code: at least one digit, at most 3 letters in a row
    level = 0              # prior experience: 0 none, 1 basic, 2 proficient (paper, Table II)
    kind = "simulated"     # or "human"
    slot = 0               # counterbalancing slot, fixed at enrolment (tb participants new)
    seed = 1001            # simulated participants only: their random streams
    notes = "..."          # free text — never names, contacts or birth dates

    [learner]              # simulated only, optional: overrides of the population defaults
    motor.speed_m_s = 0.04

The ``slot`` is the participant's place in the study's counterbalancing order (their block
order of methods is row ``slot`` of the protocol's design, modulo its length). It is given
once, when the participant is enrolled — ``tb participants new`` takes the lowest slot no other
file of the folder holds — and never changes, so a person's plan does not depend on who else
is run in the same command, in which order people are run, or who is enrolled later.

The same format describes a person (``kind = "human"``, no seed, no ``[learner]``). The study
reads ``[learner]`` as an opaque table and passes it to whoever builds the simulated
participant; it never interprets it. Identities belong in a separate, protected key list, not
here: text that looks like personal data (names, e-mail addresses, phone numbers, birth dates)
is warned about, and ids that look like names are rejected.
"""

from __future__ import annotations

import json
import os
import re
import warnings
from pathlib import Path
from typing import Any, Literal

from pydantic import Field, PrivateAttr, field_validator, model_validator

from teachingbot_cli import config
from teachingbot_cli.config import Section
from teachingbot_cli.errors import ConfigError

POPULATION_FILE = "population.toml"
ID_PATTERN = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]{0,31}")
MAX_LETTER_RUN = 3


class PersonalDataWarning(UserWarning):
    """A participant file holds text that looks like personal data."""


def id_problem(pid: str) -> str | None:
    """Why ``pid`` is not a usable pseudonymous id, or None if it is."""
    if not ID_PATTERN.fullmatch(pid):
        return ("must be 1-32 characters of letters, digits, '-', '_' or '.', starting with a "
                "letter or digit")
    longest = max((len(r) for r in re.findall(r"[A-Za-z]+", pid)), default=0)
    if longest > MAX_LETTER_RUN or not re.search(r"\d", pid):
        return ("looks like a name; use a pseudonymous code such as P1-3 (at least one digit, "
                f"at most {MAX_LETTER_RUN} letters in a row)")
    return None


class Participant(Section):
    """One participant file."""

    id: str
    level: Literal[0, 1, 2] = Field(description="prior experience: 0 none, 1 basic, 2 proficient")
    kind: Literal["simulated", "human"]
    slot: int | None = Field(default=None, ge=0, lt=1_000_000,
                             description="counterbalancing slot, fixed at enrolment")
    seed: int | None = Field(default=None, ge=0, lt=2**63)
    notes: str = ""
    learner: dict[str, Any] = Field(default_factory=dict)

    _path: Path | None = PrivateAttr(default=None)

    @field_validator("id")
    @classmethod
    def _pseudonymous(cls, v: str) -> str:
        problem = id_problem(v)
        if problem:
            raise ValueError(problem)
        return v

    @model_validator(mode="after")
    def _kind_fits(self) -> Participant:
        if self.kind == "simulated" and self.seed is None:
            raise ValueError("a simulated participant needs seed = <integer>")
        if self.kind == "human" and self.seed is not None:
            raise ValueError("seed is only for simulated participants (kind = \"simulated\")")
        if self.kind == "human" and self.learner:
            raise ValueError("[learner] is only for simulated participants")
        return self

    @property
    def path(self) -> Path | None:
        """The file it was read from (None if built in code)."""
        return self._path


_PATTERNS: tuple[tuple[str, re.Pattern[str]], ...] = (
    ("an e-mail address", re.compile(r"[\w.+-]+@[\w-]+\.[\w.-]+")),
    ("a phone number", re.compile(r"(?<![\w.])\+?\d(?:[\s().-]?\d){6,}(?![\w.])")),
    ("a date", re.compile(r"\b\d{4}-\d{1,2}-\d{1,2}\b|\b\d{1,2}[./]\d{1,2}[./]\d{2,4}\b")),
    ("a birth date", re.compile(r"\b(born|birth|birthday|dob|d\.o\.b)\b", re.IGNORECASE)),
    ("a name", re.compile(r"\b(name|surname|first name|last name)\b", re.IGNORECASE)),
    ("a name", re.compile(r"\b(Mr|Mrs|Ms|Miss|Dr|Prof)\.?\s+[A-Z]")),
    ("a name", re.compile(r"\b[A-Z][a-z]+\s+[A-Z][a-z]+\b")),
    ("an address or document number",
     re.compile(r"\b(address|street|passport|student id|matric)\b", re.IGNORECASE)),
)


def personal_data_findings(text: str) -> list[str]:
    """What in ``text`` looks like personal data (kinds, in order, without repeats)."""
    found: list[str] = []
    for kind, pattern in _PATTERNS:
        if pattern.search(text) and kind not in found:
            found.append(kind)
    return found


def _strings(value: Any, prefix: str) -> list[tuple[str, str]]:
    if isinstance(value, str):
        return [(prefix, value)]
    if isinstance(value, dict):
        return [x for k, v in value.items() for x in _strings(v, f"{prefix}.{k}")]
    if isinstance(value, list):
        return [x for i, v in enumerate(value) for x in _strings(v, f"{prefix}[{i}]")]
    return []


def personal_data_warnings(p: Participant) -> list[str]:
    """One message per field whose text looks like personal data."""
    where = p.path or p.id
    out = []
    for name, text in [("notes", p.notes), *_strings(p.learner, "learner")]:
        kinds = personal_data_findings(text)
        if kinds:
            out.append(f"{where}: {name} looks like it holds personal data "
                       f"({', '.join(kinds)}); participant files are pseudonymous — keep "
                       "identities in a separate, protected key list")
    return out


def load_participant(path: str | os.PathLike[str], warn: bool = True) -> Participant:
    """Read one participant file; problems are one-line ``ConfigError``s, personal-data-looking
    text a :class:`PersonalDataWarning`."""
    path = Path(path)
    data = config.read_toml(path)
    p = config.validate(Participant, data, path)
    p._path = path
    if warn:
        for msg in personal_data_warnings(p):
            warnings.warn(msg, PersonalDataWarning, stacklevel=2)
    return p


def population_for(folder: str | os.PathLike[str]) -> Path:
    """The population file simulated participants of ``folder`` are made with: the
    ``population.toml`` beside them, else ``participants/population.toml``."""
    from teachingbot_cli.paths import PARTICIPANTS_DIR

    beside = Path(folder) / POPULATION_FILE
    return beside if beside.is_file() else PARTICIPANTS_DIR / POPULATION_FILE


def participant_files(folder: str | os.PathLike[str]) -> list[Path]:
    """The participant files of ``folder``: every ``*.toml`` but ``population.toml``."""
    folder = Path(folder)
    if not folder.is_dir():
        raise ConfigError(f"{folder}: not a folder of participant files")
    return sorted(f for f in folder.glob("*.toml") if f.name != POPULATION_FILE)


def load_participants(folder: str | os.PathLike[str], warn: bool = True) -> list[Participant]:
    """Every participant of ``folder``, sorted by id; a duplicate id is an error."""
    files = participant_files(folder)
    if not files:
        raise ConfigError(f"{folder}: no participant files (*.toml); create some with "
                          "`tb participants new`")
    seen: dict[str, Path] = {}
    out = []
    for f in files:
        p = load_participant(f, warn=warn)
        if p.id in seen:
            raise ConfigError(f"{f}: id {p.id!r} is already used by {seen[p.id]}; ids must be "
                              "unique")
        seen[p.id] = f
        out.append(p)
    return sorted(out, key=lambda p: p.id)


def _toml_str(s: str) -> str:
    return json.dumps(s, ensure_ascii=False)


def participant_toml(pid: str, level: int, kind: str, seed: int | None, notes: str,
                     slot: int | None = None) -> str:
    """The text of a new participant file (validated before it is returned)."""
    lines = [
        "# Participant file (see teachingbot_cli/study/participants.py). Pseudonymous: no names,",
        "# contacts or birth dates here.",
        f"id = {_toml_str(pid)}",
        f"level = {level}            # prior experience: 0 none, 1 basic, 2 proficient",
        f"kind = {_toml_str(kind)}",
    ]
    if slot is not None:
        lines.append(f"{f'slot = {slot}':<21}# counterbalancing slot: fixed at enrolment, "
                     "never edit")
    if seed is not None:
        lines.append(f"seed = {seed}")
    lines.append(f"notes = {_toml_str(notes)}")
    if kind == "simulated":
        lines += ["", "# [learner]  # optional overrides of participants/population.toml, e.g.",
                  "# motor.speed_m_s = 0.05"]
    text = "\n".join(lines) + "\n"
    import tomllib

    config.validate(Participant, tomllib.loads(text), f"participant {pid}")
    return text


def free_slot(taken: set[int]) -> int:
    """The lowest slot nobody holds: a new enrolment continues the counterbalancing order (or
    fills the place of a participant whose file was removed)."""
    return next(i for i in range(len(taken) + 1) if i not in taken)


def folder_slots(folder: str | os.PathLike[str]) -> dict[int, list[Path]]:
    """Slot → the files of ``folder`` that hold it (files that do not load are left out)."""
    out: dict[int, list[Path]] = {}
    folder = Path(folder)
    if not folder.is_dir():
        return out
    for f in participant_files(folder):
        try:
            p = load_participant(f, warn=False)
        except ConfigError:
            continue
        if p.slot is not None:
            out.setdefault(p.slot, []).append(f)
    return out


def check_slots(participants: list[Participant]) -> None:
    """Every participant has a slot of their own — among those given and among the other files
    of their folders (a copied file keeps the slot of the one it was copied from)."""
    folders: dict[Path, dict[int, list[Path]]] = {}
    for p in participants:
        if p.path is not None and p.path.parent not in folders:
            folders[p.path.parent] = folder_slots(p.path.parent)
    taken = {s for slots in folders.values() for s in slots}
    taken |= {p.slot for p in participants if p.slot is not None}
    holders: dict[int, Participant] = {}
    for p in participants:
        where = p.path or p.id
        if p.slot is None:
            raise ConfigError(f"{where}: no counterbalancing slot: add slot = "
                              f"{free_slot(taken)} (the lowest free one); a slot is given once, "
                              "at enrolment (`tb participants new` writes it), and fixes the "
                              "participant's block order")
        other = holders.get(p.slot)
        if other is None and p.path is not None:
            for f in folders[p.path.parent].get(p.slot, []):
                if f.resolve() != p.path.resolve():
                    other = load_participant(f, warn=False)
                    break
        if other is not None and other.id != p.id:
            raise ConfigError(f"{where}: slot {p.slot} is also the slot of {other.id} "
                              f"({other.path or other.id}); each participant has their own: "
                              f"give {p.id} slot {free_slot(taken)} (a copied file keeps the "
                              "slot of the one it was copied from)")
        holders[p.slot] = p


def default_seed(pid: str) -> int:
    """A seed derived from the id (stable across machines), used when none is given."""
    import hashlib

    return int.from_bytes(hashlib.blake2b(pid.encode(), digest_size=4).digest(), "little")


def new_participant(folder: str | os.PathLike[str], pid: str, level: int, kind: str = "simulated",
                    seed: int | None = None, notes: str = "", slot: int | None = None) -> Path:
    """Enrol a participant: write ``<folder>/<id>.toml`` with the lowest free counterbalancing
    slot of the folder (or ``slot``); refuses to overwrite, to reuse an id, a seed or a slot."""
    problem = id_problem(pid)
    if problem:
        raise ConfigError(f"id {pid!r}: {problem}")
    folder = Path(folder)
    target = folder / f"{pid}.toml"
    if target.exists():
        raise ConfigError(f"{target} already exists; choose another id or edit that file")
    if kind == "simulated" and seed is None:
        seed = default_seed(pid)
    if kind == "human" and seed is not None:
        raise ConfigError("--seed is only for simulated participants")
    taken: dict[int, Path] = {}
    if folder.is_dir():
        for f in participant_files(folder):
            try:
                other = load_participant(f, warn=False)
            except ConfigError:
                continue
            if other.id == pid:
                raise ConfigError(f"id {pid!r} is already used by {f}")
            if seed is not None and other.seed == seed:
                raise ConfigError(f"seed {seed} is already used by {f}; pass another --seed")
            if other.slot is not None:
                taken[other.slot] = f
    if slot is None:
        slot = free_slot(set(taken))
    elif slot in taken:
        raise ConfigError(f"slot {slot} is already held by {taken[slot]}; leave --slot out to "
                          f"take the lowest free one ({free_slot(set(taken))})")
    text = participant_toml(pid, level, kind, seed, notes, slot)
    for msg in personal_data_findings(notes):
        warnings.warn(f"notes look like they hold personal data ({msg})", PersonalDataWarning,
                      stacklevel=2)
    folder.mkdir(parents=True, exist_ok=True)
    with target.open("x", encoding="utf-8") as f:
        f.write(text)
    return target
