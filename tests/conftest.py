"""Test-wide settings: CPU-sized torch runs.

The suite runs in two pytest-xdist workers (``addopts`` in pyproject.toml); each then
computes with one torch thread, so the two workers share two cores without
oversubscribing them, and so do the command-line runs the tests start. A run in one
process (``python -m pytest -n 0``) uses two threads.
"""

import os

import pytest
import torch

IN_WORKER = "PYTEST_XDIST_WORKER" in os.environ
THREADS = 1 if IN_WORKER else 2

if IN_WORKER:
    os.environ.setdefault("OMP_NUM_THREADS", "1")


@pytest.fixture(autouse=True)
def _torch_threads():
    threads = torch.get_num_threads()
    torch.set_num_threads(THREADS)
    yield
    torch.set_num_threads(threads)
