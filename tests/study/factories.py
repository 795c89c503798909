"""Participant factories for runner tests (``SessionJob.factory``): the simulated participant
with an operator that stops the session before its first writing, so that a test sees what
the runner planned and recorded up front without paying for the writings."""

from __future__ import annotations

from teachingbot_cli.simulation import make_participant
from teachingbot_cli.study.operator import Action, AutoOperator


class StopBeforeFirstWriting(AutoOperator):
    def before_writing(self, request, guided):
        return Action("abort", "test: plan only")


def plan_only(participant, protocol, *, capture=None, robot="sim"):
    return make_participant(participant, protocol, capture=capture, robot=robot,
                            operator=StopBeforeFirstWriting())


PLAN_ONLY = "tests.study.factories:plan_only"
