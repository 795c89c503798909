"""The paper protocol's trajectory and impedance settings, for the reference tests."""

import pytest


@pytest.fixture
def traj(paper_protocol):
    return paper_protocol.trajectory


@pytest.fixture
def imp(paper_protocol):
    return paper_protocol.impedance
