"""Runs one franka-sim server with the arm's limits enforced (started by ``robot.franka_simulator``
with franka-sim's own interpreter: this file imports nothing of the project).

    python franka_sim_server.py HOST

Serves libfranka on HOST:1337, no gripper, no viewer, with ``enforce_motion_limits`` and
``enforce_comm_constraints``; SIGTERM shuts it down cleanly. The FR3 model comes from
``$FR3_MJCF`` (no download).
"""

import logging
import signal
import sys


def main() -> None:
    logging.basicConfig(level=logging.INFO,
                        format="%(asctime)s %(levelname)s %(name)s: %(message)s")
    from franka_sim import FrankaSimServer

    server = FrankaSimServer(host=sys.argv[1], port=1337, enable_vis=False,
                             enable_gripper=False, enforce_comm_constraints=True,
                             enforce_motion_limits=True)

    def on_term(*_):
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, on_term)
    try:
        server.start()
    except KeyboardInterrupt:
        pass
    finally:
        server.stop()


if __name__ == "__main__":
    main()
