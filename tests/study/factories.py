"""Participant factories for runner tests (``SessionJob.factory``): the simulated participant
with an operator that stops the session before its first writing, so that a test sees what
the runner planned and recorded up front without paying for the writings."""

from __future__ import annotations

import os
import time
from pathlib import Path

from teachingbot_cli.simulation import make_participant
from teachingbot_cli.study.operator import Action, AutoOperator


class StopBeforeFirstWriting(AutoOperator):
    def before_writing(self, request, guided):
        return Action("abort", "test: plan only")


def plan_only(participant, protocol, *, capture=None, robot="sim"):
    return make_participant(participant, protocol, capture=capture, robot=robot,
                            operator=StopBeforeFirstWriting())


PLAN_ONLY = "tests.study.factories:plan_only"


class WaitForGo(AutoOperator):
    """Holds the session before its second writing until the file ``go`` exists (at most two
    minutes), so that a test can act while the session is certainly running."""

    def __init__(self, go: Path):
        self.go, self.n = go, 0

    def before_writing(self, request, guided):
        self.n += 1
        if self.n == 2:
            deadline = time.monotonic() + 120
            while not self.go.exists():
                if time.monotonic() > deadline:
                    return Action("abort", "test: no go")
                time.sleep(0.05)
        return Action("continue")


def wait_for_go(participant, protocol, *, capture=None, robot="sim"):
    go = Path(os.environ["TB_TEST_GO"])
    return make_participant(participant, protocol, capture=capture, robot=robot,
                            operator=WaitForGo(go))


WAIT_FOR_GO = "tests.study.factories:wait_for_go"


class StopAfterFirstWriting(AutoOperator):
    def __init__(self):
        self.n = 0

    def before_writing(self, request, guided):
        self.n += 1
        return Action("abort", "test: one writing") if self.n == 2 else Action("continue")


def one_writing(participant, protocol, *, capture=None, robot="sim"):
    return make_participant(participant, protocol, capture=capture, robot=robot,
                            operator=StopAfterFirstWriting())


ONE_WRITING = "tests.study.factories:one_writing"
