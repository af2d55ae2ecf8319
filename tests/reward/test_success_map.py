"""Success-rate maps: grid, file round trip, resumable build, periodic interpolation, plot."""

import functools
import json
import math
from pathlib import Path

import numpy as np
import pytest

from sadem.cli import main
from sadem.reward.success_map import (
    PAPER_GRID,
    Decisions,
    Grid,
    SuccessFunction,
    SuccessMap,
    SuccessMapMeta,
    build_success_map,
    load_map_directory,
    map_filename,
    plot,
    synthetic_trial,
    trial_seed,
)

# 3 x 3 x 3 cells: keeps the build tests fast.
SMALL_GRID = Grid.regular(0.04, 0.04, 3)


def small_meta(**overrides):
    values = {
        "object_name": "box",
        "strategy": "poke",
        "k_s": 500.0,
        "policy": "synthetic",
        "seed": 3,
        "trials": 2,
        "grid": SMALL_GRID,
    }
    values.update(overrides)
    return SuccessMapMeta(**values)


def logging_trial(object_name, strategy, stiffness, target, seed, *, log_dir, fail_after=None):
    """Records every call as a file (exclusive create, so a rerun of a trial fails loudly)
    and raises once ``fail_after`` trials have been logged."""
    log = Path(log_dir)
    if fail_after is not None and len(list(log.iterdir())) >= fail_after:
        raise RuntimeError("simulated interruption")
    x, y, theta = target
    (log / f"{x:+.3f}_{y:+.3f}_{theta:.3f}_{seed}").open("x").close()
    return bool(seed % 2)


def _completed_map(meta, rng):
    successes = rng.integers(0, meta.trials + 1, size=meta.grid.shape)
    return SuccessMap(meta, successes)


# --------------------------------------------------------------------------- grid and files


def test_paper_grid():
    assert PAPER_GRID.shape == (11, 11, 6)
    np.testing.assert_allclose(PAPER_GRID.x, np.arange(-5, 6) * 0.04, atol=1e-12)
    assert PAPER_GRID.x[0] == -0.2 and PAPER_GRID.x[-1] == 0.2
    assert PAPER_GRID.y == PAPER_GRID.x
    np.testing.assert_allclose(PAPER_GRID.theta, np.arange(6) * math.pi / 3)
    assert SuccessMapMeta("box", "flip", 500.0, "scripted", 0).grid == PAPER_GRID


def test_empty_map_has_no_rates():
    smap = SuccessMap.empty(SuccessMapMeta("box", "flip", 500.0, "scripted", 0))
    assert smap.rates.shape == (11, 11, 6)
    assert np.isnan(smap.rates).all()
    assert not smap.is_complete and smap.trials == 10


def test_save_load_round_trip(tmp_path):
    meta = SuccessMapMeta("bottle", "flip", math.inf, "ckpt.zip", 7, trials=10)
    smap = _completed_map(meta, np.random.default_rng(0))
    smap.successes[1, 2, 3] = -1  # a partial map round-trips too
    path = smap.save(tmp_path / "m.npz")
    loaded = SuccessMap.load(path)
    assert loaded.meta == meta
    np.testing.assert_array_equal(loaded.successes, smap.successes)
    np.testing.assert_array_equal(np.isnan(loaded.rates), np.isnan(smap.rates))
    assert [p.name for p in tmp_path.iterdir()] == ["m.npz"]  # no temporary left behind


def test_load_errors(tmp_path):
    with pytest.raises(FileNotFoundError, match="no success map"):
        SuccessMap.load(tmp_path / "missing.npz")
    (tmp_path / "junk.npz").write_bytes(b"not a zip")
    with pytest.raises(ValueError, match="junk.npz is not a success map"):
        SuccessMap.load(tmp_path / "junk.npz")
    # A NumPy file of another kind: an array, and an archive of other arrays.
    np.save(tmp_path / "array.npy", np.zeros(3))
    with pytest.raises(ValueError, match="array.npy is not a success map"):
        SuccessMap.load(tmp_path / "array.npy")
    np.savez(tmp_path / "other.npz", a=np.zeros(3))
    with pytest.raises(ValueError, match="other.npz is not a success map.*no format, meta"):
        SuccessMap.load(tmp_path / "other.npz")
    (tmp_path / "empty.npz").write_bytes(b"")  # a save killed before it wrote
    with pytest.raises(ValueError, match="empty.npz is not a success map"):
        SuccessMap.load(tmp_path / "empty.npz")


def test_meta_validation():
    with pytest.raises(ValueError, match="'push'"):
        small_meta(strategy="push")
    with pytest.raises(ValueError, match="k_s must be > 0"):
        small_meta(k_s=-1.0)
    with pytest.raises(ValueError, match="trials"):
        small_meta(trials=0)
    with pytest.raises(ValueError, match="theta"):
        Grid((0.0, 1.0), (0.0, 1.0), (0.0, 7.0))


def test_map_filename_and_directory(tmp_path):
    metas = [small_meta(strategy=s, k_s=k) for s in ("poke", "flip") for k in (50.0, 500.0)]
    for meta in metas:
        SuccessMap.empty(meta).save(tmp_path / map_filename(meta))
    assert map_filename(small_meta(object_name="my box/1")) == "my-box-1__poke__k500.npz"
    # What a build killed mid-save leaves: the atomic write's hidden temporary.
    (tmp_path / ".box__poke__k50.x1y2z3.npz").write_bytes(b"")
    maps = load_map_directory(tmp_path)
    assert set(maps) == {("box", m.strategy, m.k_s) for m in metas}


# --------------------------------------------------------------------------- building


def test_build_in_process(tmp_path):
    meta = small_meta()
    smap = build_success_map(synthetic_trial, meta, tmp_path / "m.npz", progress=False)
    assert smap.is_complete
    assert SuccessMap.load(tmp_path / "m.npz").successes.tolist() == smap.successes.tolist()
    # poke succeeds far from the edge of the synthetic world, so the centre is non-zero
    assert smap.rates[1, 1].min() > 0.0


def test_resume_after_interruption_reruns_no_finished_cell(tmp_path):
    meta = small_meta()
    log = tmp_path / "log"
    log.mkdir()
    path = tmp_path / "m.npz"
    failing = functools.partial(logging_trial, log_dir=log, fail_after=10)
    with pytest.raises(RuntimeError, match="simulated interruption"):
        build_success_map(failing, meta, path, progress=False)
    partial_map = SuccessMap.load(path)
    assert int(partial_map.done.sum()) == 5  # 10 trials = 5 cells of 2 trials, all on disk

    # Resuming: the exclusive-create log would raise FileExistsError on any rerun trial.
    resumed = build_success_map(
        functools.partial(logging_trial, log_dir=log), meta, path, progress=False
    )
    assert resumed.is_complete
    assert len(list(log.iterdir())) == 27 * 2
    np.testing.assert_array_equal(
        resumed.successes[partial_map.done], partial_map.successes[partial_map.done]
    )

    # The same map as an uninterrupted build: trial seeds depend on the cell only.
    fresh_log = tmp_path / "fresh"
    fresh_log.mkdir()
    fresh = build_success_map(
        functools.partial(logging_trial, log_dir=fresh_log),
        meta,
        tmp_path / "f.npz",
        progress=False,
    )
    np.testing.assert_array_equal(fresh.successes, resumed.successes)


def test_parallel_build_resumes_and_matches_serial(tmp_path):
    meta = small_meta(trials=1)
    log = tmp_path / "log"
    log.mkdir()
    path = tmp_path / "m.npz"
    with pytest.raises(RuntimeError, match="simulated interruption"):
        build_success_map(
            functools.partial(logging_trial, log_dir=log, fail_after=8),
            meta,
            path,
            n_workers=2,
            progress=False,
        )
    done_before = SuccessMap.load(path).done
    # every trial that ran (one per cell) was recorded: nothing finished was lost
    assert int(done_before.sum()) == len(list(log.iterdir())) >= 8
    resumed = build_success_map(
        functools.partial(logging_trial, log_dir=log), meta, path, n_workers=2, progress=False
    )
    assert resumed.is_complete and len(list(log.iterdir())) == 27
    serial = build_success_map(synthetic_trial, meta, tmp_path / "s.npz", progress=False)
    parallel = build_success_map(
        synthetic_trial, meta, tmp_path / "p.npz", n_workers=2, progress=False
    )
    np.testing.assert_array_equal(serial.successes, parallel.successes)


def test_resume_refuses_different_metadata(tmp_path):
    path = tmp_path / "m.npz"
    build_success_map(synthetic_trial, small_meta(trials=1), path, progress=False)
    with pytest.raises(ValueError, match=r"cannot resume .*seed: 4 != 3"):
        build_success_map(synthetic_trial, small_meta(trials=1, seed=4), path, progress=False)
    with pytest.raises(ValueError, match="strategy: 'flip' != 'poke'"):
        build_success_map(
            synthetic_trial, small_meta(trials=1, strategy="flip"), path, progress=False
        )


def test_build_rejects_bad_trial_functions(tmp_path):
    with pytest.raises(TypeError, match="must return a bool"):
        build_success_map(lambda *args: 1, small_meta(trials=1), tmp_path / "a.npz", progress=False)
    with pytest.raises(TypeError, match="cannot be sent to worker processes"):
        build_success_map(
            lambda *args: True,
            small_meta(trials=1),
            tmp_path / "b.npz",
            n_workers=2,
            progress=False,
        )
    with pytest.raises(ValueError, match="n_workers"):
        build_success_map(synthetic_trial, small_meta(), tmp_path / "c.npz", n_workers=0)


def test_trial_seed_depends_on_cell_and_trial():
    seeds = {
        trial_seed(0, (i, j, k), t)
        for i in range(3)
        for j in range(3)
        for k in range(3)
        for t in range(2)
    }
    assert len(seeds) == 54
    assert trial_seed(0, (1, 2, 3), 0) == trial_seed(0, (1, 2, 3), 0)
    assert trial_seed(0, (1, 2, 3), 0) != trial_seed(1, (1, 2, 3), 0)


# --------------------------------------------------------------------------- interpolation


@pytest.fixture(scope="module")
def paper_map():
    meta = SuccessMapMeta("box", "flip", 500.0, "synthetic", 0, trials=10)
    return _completed_map(meta, np.random.default_rng(1))


def test_interpolation_hits_grid_values(paper_map):
    function = SuccessFunction(paper_map)
    gx, gy, gt = np.meshgrid(PAPER_GRID.x, PAPER_GRID.y, PAPER_GRID.theta, indexing="ij")
    np.testing.assert_allclose(function(gx, gy, gt), paper_map.rates, atol=1e-12)


def test_interpolation_is_periodic_in_theta(paper_map):
    function = SuccessFunction(paper_map)
    rng = np.random.default_rng(2)
    x, y = rng.uniform(-0.2, 0.2, (2, 200))
    theta = rng.uniform(0.0, 2.0 * math.pi, 200)
    base = function(x, y, theta)
    np.testing.assert_allclose(function(x, y, theta + 2.0 * math.pi), base, atol=1e-12)
    np.testing.assert_allclose(function(x, y, theta - 4.0 * math.pi), base, atol=1e-12)


def test_interpolation_wraps_between_last_and_first_theta(paper_map):
    # halfway between theta = 5 pi / 3 and 2 pi == 0: the mean of the two (linear)
    function = SuccessFunction(paper_map)
    expected = 0.5 * (paper_map.rates[3, 4, 5] + paper_map.rates[3, 4, 0])
    x, y = PAPER_GRID.x[3], PAPER_GRID.y[4]
    assert function(x, y, 11.0 * math.pi / 6.0) == pytest.approx(expected)
    assert function(x, y, -math.pi / 6.0) == pytest.approx(expected)


def test_interpolation_between_cells_and_clamped(paper_map):
    function = SuccessFunction(paper_map)
    rates = paper_map.rates
    midpoint = function(0.5 * (PAPER_GRID.x[2] + PAPER_GRID.x[3]), PAPER_GRID.y[0], 0.0)
    assert midpoint == pytest.approx(0.5 * (rates[2, 0, 0] + rates[3, 0, 0]))
    assert function(0.35, -0.3, math.pi / 3) == pytest.approx(rates[10, 0, 1])
    assert isinstance(function(0.0, 0.0, 0.0), float)
    assert function(np.zeros((4, 5)), 0.0, 0.0).shape == (4, 5)
    with pytest.raises(ValueError, match="theta_z must be finite"):
        function(0.0, 0.0, math.nan)


def test_interpolation_needs_complete_map():
    smap = SuccessMap.empty(small_meta())
    with pytest.raises(ValueError, match="27 of 27 cells not measured"):
        SuccessFunction(smap)


# --------------------------------------------------------------------------- plot and CLI


def test_plot_writes_png(tmp_path, paper_map):
    out = plot(paper_map, math.radians(166.9), tmp_path / "fig8.png", resolution=21)
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    partial = SuccessMap.empty(small_meta())
    partial.successes[0, 0, 0] = 1
    assert plot(partial, 0.0, tmp_path / "partial.png").is_file()


def test_cli_build_and_plot(tmp_path, capsys):
    out_dir = tmp_path / "maps"
    argv = [
        "success-map",
        "build",
        "--policy",
        "synthetic",
        "--objects",
        "box",
        "--strategy",
        "poke",
        "--stiffness",
        "500",
        "--trials",
        "1",
        "--out-dir",
        str(out_dir),
        "--no-progress",
    ]
    assert main(argv) == 0
    path = out_dir / "box__poke__k500.npz"
    assert SuccessMap.load(path).is_complete
    assert main(["success-map", "plot", str(path), "--theta", "90"]) == 0
    assert path.with_suffix(".png").is_file()
    assert main(["success-map", "plot", str(tmp_path / "none.npz")]) == 2
    assert "no success map" in capsys.readouterr().err

    # Fig. 8 (c, g): the decisions of the map's object and strategy, drawn on it.
    def record(obj, kind, x, success, stiffness="soft"):
        return {
            "object": obj,
            "stiffness": stiffness,
            "action_type": kind,
            "planned_pos": [x, 0.05, 0.03],
            "planned_yaw": 1.0,
            "success": success,
        }

    records = [record("box", "poke", 0.1, True), record("box", "poke", -0.1, False)]
    records += [record("box", "flip", 0.0, True), record("cereal_box", "poke", 0.0, True)]
    records += [record("box", "poke", 0.0, True, stiffness="rigid")]  # the map is k_s 500
    decided = tmp_path / "decided.json"
    decided.write_text(json.dumps({"records": records}))
    argv = ["success-map", "plot", str(path), "--decisions", str(decided), "--out"]
    capsys.readouterr()
    assert main([*argv, str(tmp_path / "decided.png")]) == 0
    assert "2 decisions of poke on soft box" in capsys.readouterr().out
    plain = path.with_suffix(".png").read_bytes()
    assert (tmp_path / "decided.png").read_bytes()[:4] == b"\x89PNG"
    assert (tmp_path / "decided.png").read_bytes() != plain
    decided.write_text(json.dumps({"episodes": 3}))
    assert main([*argv, str(tmp_path / "bad.png")]) == 2
    assert "is not the output of sadem eval high --out" in capsys.readouterr().err
    assert not (tmp_path / "bad.png").exists()
    nan = Decisions(np.array([[np.nan, 0.0]]), np.zeros(1), np.ones(1, bool))
    with pytest.raises(ValueError, match="non-finite"):
        plot(SuccessMap.load(path), 0.0, tmp_path / "nan.png", decisions=nan)


def test_cli_build_rejects_unknown_policy(tmp_path, capsys):
    argv = [
        "success-map",
        "build",
        "--policy",
        str(tmp_path / "missing.zip"),
        "--objects",
        "box",
        "--strategy",
        "flip",
        "--stiffness",
        "500",
    ]
    assert main(argv) == 2
    assert "missing.zip" in capsys.readouterr().err


def test_format_1_maps_with_a_stiffness_field_load():
    meta = small_meta().to_dict()
    meta["stiffness"] = meta.pop("k_s")
    assert SuccessMapMeta.from_dict(meta) == small_meta()
