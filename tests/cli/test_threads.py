"""``sadem --torch-threads``: every command's torch thread count, and its default."""

from __future__ import annotations

import pytest
import torch

from sadem.cli import build_parser, default_torch_threads, torch_threads


def test_torch_threads_sets_the_count_inside_the_block_and_restores_it():
    before = torch.get_num_threads()
    with torch_threads(3):
        assert torch.get_num_threads() == 3
    assert torch.get_num_threads() == before


def test_torch_threads_restores_the_count_when_the_command_fails():
    before = torch.get_num_threads()
    with pytest.raises(ValueError, match="bad object"), torch_threads(3):
        raise ValueError("bad object")
    assert torch.get_num_threads() == before


@pytest.mark.parametrize(("env", "expected"), [(None, 1), ("4", 4), ("0", 1), ("two", 1)])
def test_default_threads_follow_omp_num_threads_else_one(monkeypatch, env, expected):
    if env is None:
        monkeypatch.delenv("OMP_NUM_THREADS", raising=False)
    else:
        monkeypatch.setenv("OMP_NUM_THREADS", env)
    assert default_torch_threads() == expected


def test_torch_threads_flag_refuses_zero(capsys):
    with pytest.raises(SystemExit):
        build_parser().parse_args(["--torch-threads", "0", "objects"])
    assert "expected a positive integer, got '0'" in capsys.readouterr().err
