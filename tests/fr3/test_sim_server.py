"""The test simulator's own start-up: the loopback address it chose can be taken by another
process before the server binds it (nothing can hold it in between: libfranka's port is fixed,
so the server must bind the address itself); the server then moves to the next free one
instead of the FR3 tests being skipped."""

from __future__ import annotations

import socket

import pytest

# franka-sim keeps real time (a command late by 20 ticks is a reflex): `make test` runs these
# alone, after the rest of the suite, not beside another worker
pytestmark = pytest.mark.realtime


def test_an_address_taken_meanwhile_is_given_up_for_the_next_free_one():
    from teachingbot_cli.robot.franka_simulator import PORT, SimServer, SimUnavailable

    try:
        server = SimServer()
    except SimUnavailable as e:
        pytest.skip(f"franka-sim cannot run here: {e}")
    chosen = server.host
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as other:
        other.bind((chosen, PORT))  # another process, between the choice and the start
        other.listen(1)
        try:
            server.start(timeout_s=60)
        except SimUnavailable as e:
            if "Address already in use" in str(e):
                raise  # the failure under test, not an environment without the simulator
            pytest.skip(f"franka-sim cannot run here: {e}")
        try:
            assert server.host != chosen
            assert "Server ready" in server.log.read_text(errors="replace")
            with socket.create_connection((server.host, PORT), timeout=5):
                pass
        finally:
            server.stop()
    assert server.proc.poll() is not None


def test_an_address_given_by_the_caller_is_not_changed():
    from teachingbot_cli.robot.franka_simulator import PORT, SimServer, SimUnavailable

    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as other:
        other.bind(("127.0.0.251", PORT))
        other.listen(1)
        try:
            server = SimServer(host="127.0.0.251")
        except SimUnavailable as e:
            pytest.skip(f"franka-sim cannot run here: {e}")
        with pytest.raises(SimUnavailable, match="Address already in use"):
            server.start(timeout_s=60)
        assert server.host == "127.0.0.251"
