"""The local Dask cluster's workers run without the background work a session does not need
(statistical profiler, 20 ms event-loop checks, frequent system and memory polls)."""

from __future__ import annotations

import pytest


def test_local_cluster_workers_get_the_quiet_settings():
    pytest.importorskip("distributed", reason="needs the [cluster] extra (dask[distributed])")
    from teachingbot_cli.study.executors import WORKER_CONFIG, DaskCluster

    def settings(keys):
        import dask

        return {k: dask.config.get(k) for k in keys}

    with DaskCluster("local:1") as cluster:
        got = cluster.client.run(settings, list(WORKER_CONFIG))
    assert list(got.values()) == [WORKER_CONFIG]
