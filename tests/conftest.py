"""Shared test configuration: headless matplotlib, no progress bars."""

import logging
import os

os.environ.setdefault("MPLBACKEND", "Agg")
os.environ.setdefault("NANOFB_NO_PROGRESS", "1")

import matplotlib  # noqa: E402

matplotlib.use("Agg")

import pytest  # noqa: E402


@pytest.fixture(scope="module")
def client():
    """A real two-process Dask ``LocalCluster`` and its client (one per test module that asks)."""
    import distributed  # Dask's cluster is heavy: imported only by the modules that use this fixture

    cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                       dashboard_address=":0", silence_logs=logging.ERROR)
    with distributed.Client(cluster) as c:
        yield c
    cluster.close()
