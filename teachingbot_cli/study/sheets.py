"""Practice sheets for a participant: one labelled box per unguided writing of the session.

The writings whose image the study measures are the unguided ones (Algorithm 1): the L
pre-test and L evaluation writings of every character and, for a method whose teaching
iterations are unguided (font copy), its M practice writings. They are listed in the order
the participant's session asks for them (the assignment of ``study.assignment``: its groups,
block order and character order), each with the key the session gives it, so that a photo of
a sheet is matched to its writing by the label, whatever order the photos arrive in.

A retry (``木/pretest/1/retry1``) is written on a fresh copy of the same sheet
(``tb sheet make … --writing 木/pretest/1``): its label is the writing's key without the retry.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from teachingbot_cli.characters import sheet
from teachingbot_cli.errors import TBError


@dataclass(frozen=True)
class SheetWriting:
    key: str
    char: str
    phase: str
    trial: int
    method: str

    @property
    def caption(self) -> str:
        # the character itself is never printed: pre-test and evaluation are done without it
        return f"U+{ord(self.char):04X} · {self.phase} {self.trial} · {self.method}"


def session_writings(protocol, participant_id: str, slot: int) -> list[SheetWriting]:
    """The unguided writings of one participant's session, in session order."""
    from teachingbot_cli.characters.reference import reference_for
    from teachingbot_cli.study.assignment import assign
    from teachingbot_cli.study.methods import get_method

    s = protocol.study
    counts = {c: reference_for(protocol, c).n_strokes for c in protocol.characters.set}
    plan = assign(participant_id, slot, protocol.characters.set, counts, s.methods, s.seed,
                  s.counterbalance, s.block_order)
    out: list[SheetWriting] = []
    for char, method in plan.schedule:
        phases = [("pretest", s.repetitions)]
        if not get_method(method).guided:
            phases.append(("teaching", s.iterations))
        phases.append(("evaluation", s.repetitions))
        for phase, n in phases:
            out += [SheetWriting(f"{char}/{phase}/{t}", char, phase, t, method)
                    for t in range(1, n + 1)]
    return out


def sheet_pages(protocol, participant_id: str, writings: Sequence[SheetWriting],
                paper: str = "a4", grid: str = "none") -> list[sheet.SheetPage]:
    """The printed pages: as many boxes per page as fit, in the writings' order."""
    if grid not in sheet.GRIDS:
        raise TBError(f"--grid {grid!r}: use one of {', '.join(sheet.GRIDS)}")
    box_mm = protocol.page.char_box_m * 1000.0
    layout = sheet.sheet_layout(paper, box_mm)
    per_page = len(layout.origins)
    pages = []
    n_pages = (len(writings) + per_page - 1) // per_page
    for p in range(n_pages):
        chunk = writings[p * per_page:(p + 1) * per_page]
        labels = tuple(sheet.SheetLabel(participant_id, w.key, box_mm, slot)
                       for slot, w in enumerate(chunk))
        header = (f"TeachingBot · protocol {protocol.protocol.name} · {participant_id} · "
                  f"page {p + 1} of {n_pages} · write inside the box; keep the corner marks and "
                  "the code in the photo")
        pages.append(sheet.SheetPage(layout, labels, header,
                                     tuple(f"{participant_id} · {w.caption}" for w in chunk),
                                     grid))
    return pages


def resolve_participant(spec: str, folder: Path | None) -> tuple[str, Path | None, int | None]:
    """``spec`` is a participant file or an id (found in ``folder``): (id, its file or None,
    the counterbalancing slot the file records, fixed at enrolment, or None)."""
    from teachingbot_cli.study.participants import id_problem, load_participant, participant_files

    path = Path(spec)
    if path.suffix == ".toml" or path.is_file():
        p = load_participant(path, warn=False)
        return p.id, path, p.slot
    if folder is not None and folder.is_dir():
        for f in participant_files(folder):
            p = load_participant(f, warn=False)
            if p.id == spec:
                return p.id, f, p.slot
    problem = id_problem(spec)
    if problem:
        raise TBError(f"--participant {spec!r}: not a participant file, and as an id it {problem}")
    return spec, None, None
