"""Shared test configuration: headless matplotlib, no progress bars."""

import os

os.environ.setdefault("MPLBACKEND", "Agg")
os.environ.setdefault("NANOFB_NO_PROGRESS", "1")

import matplotlib  # noqa: E402

matplotlib.use("Agg")
