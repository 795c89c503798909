"""Nothing in the teaching system imports the simulated learner (it is reached only through
what a person gives: writings and forces on the handle)."""

from __future__ import annotations

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[2] / "teachingbot_cli"
#: allowed to know the learner: the learner itself, the CLI, benchmarks, the simulation glue
ALLOWED = {"learner", "cli", "bench", "simulation.py"}


def learner_imports(source: str, module: str) -> list[str]:
    """Imports of ``teachingbot_cli.learner`` in ``source``, the text of module ``module``
    (dotted, e.g. ``teachingbot_cli.study.session``; relative imports resolve against it)."""
    tree = ast.parse(source, module)
    package = module.split(".")[:-1]
    found = []
    for node in ast.walk(tree):
        names = []
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = package[: len(package) - node.level + 1] if node.level else []
            mod = ".".join([*base, node.module] if node.module else base)
            names = [mod] + [f"{mod}.{a.name}" for a in node.names]
        elif isinstance(node, ast.Call) and getattr(node.func, "attr", getattr(node.func, "id", "")) \
                in ("import_module", "__import__"):
            names = [a.value for a in node.args if isinstance(a, ast.Constant)
                     and isinstance(a.value, str)]
        found += [n for n in names if n == "teachingbot_cli.learner"
                  or n.startswith("teachingbot_cli.learner.")]
    return found


def test_the_teaching_system_never_imports_the_learner():
    checked = 0
    offenders = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        top = path.relative_to(PACKAGE).parts[0]
        if top in ALLOWED:
            continue
        checked += 1
        module = ".".join(path.relative_to(PACKAGE.parent).with_suffix("").parts)
        hits = learner_imports(path.read_text(encoding="utf-8"), module)
        if hits:
            offenders[str(path.relative_to(PACKAGE))] = hits
    assert checked > 20 and not offenders, offenders


def test_the_scan_sees_every_import_form():
    """The scanner itself: absolute, from-, relative and importlib imports are caught."""
    here = "teachingbot_cli.study.probe"
    for src in ["import teachingbot_cli.learner.hand\n",
                "from teachingbot_cli.learner import learner\n",
                "from ..learner.ink import render\n",
                "from .. import learner\n",
                "import importlib\nimportlib.import_module('teachingbot_cli.learner')\n"]:
        assert learner_imports(src, here), src
    assert not learner_imports("from teachingbot_cli.study import capture\n", here)
    assert not learner_imports("from . import capture\n", here)


LEARNER = PACKAGE / "learner"


def method_reads(source: str) -> list[int]:
    """Lines of ``source`` that read an attribute named ``method`` (``request.method``,
    ``getattr(request, "method")``)."""
    tree = ast.parse(source)
    lines = [node.lineno for node in ast.walk(tree)
             if isinstance(node, ast.Attribute) and node.attr == "method"]
    lines += [node.lineno for node in ast.walk(tree)
              if isinstance(node, ast.Call) and getattr(node.func, "id", "") == "getattr"
              and any(isinstance(a, ast.Constant) and a.value == "method" for a in node.args)]
    return sorted(lines)


def test_the_learner_never_reads_which_method_it_is_taught_by():
    """A person knows what they see and feel, not the study's label for it: no module of the
    learner reads the ``method`` field of a ``WritingRequest`` (or any attribute of that name)."""
    readers = {path.name: method_reads(path.read_text(encoding="utf-8"))
               for path in sorted(LEARNER.rglob("*.py"))}
    assert len(readers) > 8 and not any(readers.values()), readers
    # the scan itself sees both forms
    assert method_reads("def f(request):\n    return request.method == 'RGW'\n") == [2]
    assert method_reads("x = getattr(req, 'method', None)\n") == [1]
    assert not method_reads("methods = 1\nrequest.key\n")


def test_the_same_writings_and_state_whatever_the_method_label(make_learner, paper_protocol):
    """Behaviourally: two learners asked for the same writings, once labelled FC/RGW and once
    TeachingBot, write the same images and pen paths and end in the same state."""
    import numpy as np

    from tests.learner.conftest import request
    from tests.learner.scripted import rigid_guide, run_guided

    def session(lr, labels):
        out = []
        for k in range(2):
            out.append(lr.write(request("P0-2", "口", "pretest", k, labels[0])))
        out.append(lr.write(request("P0-2", "口", "teaching", 1, labels[1], sees_reference=True)))
        run_guided(paper_protocol, lr.hand, "口", "口/teaching/2",
                   rigid_guide(lr.character("口").model), 4.0)
        out.append(lr.write(request("P0-2", "口", "evaluation", 0, labels[2])))
        return out

    a, b = make_learner("P0-2"), make_learner("P0-2")
    wa = session(a, ("FC", "FC", "RGW"))
    wb = session(b, ("TeachingBot", "VIC", "TeachingBot"))
    for x, y in zip(wa, wb, strict=True):
        assert np.array_equal(x.image, y.image)
        for sx, sy in zip(x.pen_path.strokes, y.pen_path.strokes, strict=True):
            assert np.array_equal(sx, sy)
    assert a.snapshot() == b.snapshot()
