"""The result cache: a hit is the run's own number, any change is a miss, and it never fails a run."""

from dataclasses import replace

import numpy as np
import pytest

from microwalk_ros.io.config import load_robot
from microwalk_ros.studies import cache, conditions
from microwalk_ros.studies.conditions import batch_speeds, experiment, variants
from microwalk_ros.studies.experiment import Condition, Numerics
from microwalk_ros.studies.sweep import run_sweep

NUM = Numerics(duration_s=0.6, transient_s=0.2, fast=True)


@pytest.fixture
def fresh(tmp_path, monkeypatch):
    """An empty cache of the test's own."""
    monkeypatch.setenv(cache.CACHE_DIR_ENV, str(tmp_path / "cache"))
    monkeypatch.delenv(cache.CACHE_SWITCH_ENV, raising=False)
    return tmp_path / "cache"


@pytest.fixture(scope="module")
def cfg():
    return load_robot("proto_80mm")


def test_every_input_of_a_run_changes_its_key(cfg, monkeypatch):
    exp = experiment(cfg, Condition(120, 30), NUM)
    base = cache.key("summary", exp, 0.6, 0.2)
    assert cache.key("summary", exp, 0.6, 0.2) == base
    k = exp.robot.first_mode_stiffness_per_mass.copy()
    k[3] *= 1 + 1e-12
    changed = [
        replace(exp, robot=replace(exp.robot, first_mode_stiffness_per_mass=k)),
        replace(exp, condition=replace(exp.condition, amplitude_v=30.000001)),
        replace(exp, run=replace(exp.run, time_step_s=exp.run.time_step_s * 2)),
        replace(exp, run=replace(exp.run, surface=replace(exp.run.surface, coefficient_of_friction=0.28))),
    ]
    keys = {cache.key("summary", e, 0.6, 0.2) for e in changed}
    keys |= {cache.key("summary", exp, 0.7, 0.2), cache.key("speed", exp, 0.6, 0.2)}
    assert base not in keys and len(keys) == 6
    monkeypatch.setattr(cache, "model_version", lambda: "another model")
    assert cache.key("summary", exp, 0.6, 0.2) != base  # a change of the code is a miss


def test_a_cached_sweep_is_the_simulated_one_and_simulates_nothing_again(cfg, fresh, monkeypatch):
    conds = [Condition(120, 30), Condition(130, 30)]
    first = run_sweep(cfg, conds, NUM, 2, seed=1, workers=1, progress=False, cache=True)
    plain = run_sweep(cfg, conds, NUM, 2, seed=1, workers=1, progress=False)
    assert [r.stats for r in first] == [r.stats for r in plain]

    def no_run(*_, **__):
        raise AssertionError("simulated although cached")

    monkeypatch.setattr(conditions, "simulate", no_run)
    again = run_sweep(cfg, conds, NUM, 2, seed=1, workers=2, progress=False, cache=True)
    assert [r.stats for r in again] == [r.stats for r in first]
    with pytest.raises(AssertionError, match="simulated although cached"):  # another seed: new runs
        run_sweep(cfg, conds, NUM, 2, seed=2, workers=1, progress=False, cache=True)


def test_a_batch_simulates_only_what_the_cache_lacks(cfg, fresh, monkeypatch):
    from microwalk_ros.core import batch

    robots = [cfg.params] + variants(cfg, 2, seed=0)
    conds = [Condition(120, 30)]
    cached = batch_speeds(cfg, conds, NUM, robots[:2], cache=True)
    asked = []
    real = batch.forward_speeds

    def counting(robots_, runs, waves, *a):
        asked.append(len(robots_))
        return real(robots_, runs, waves, *a)

    monkeypatch.setattr(batch, "forward_speeds", counting)
    both = batch_speeds(cfg, conds, NUM, robots, cache=True)
    assert asked == [1]  # the third robot alone
    assert np.array_equal(both[:, :2], cached)
    assert np.array_equal(both, batch_speeds(cfg, conds, NUM, robots))  # and as simulated afresh


def test_a_damaged_or_unwritable_cache_is_a_miss_not_a_failure(cfg, fresh, monkeypatch):
    cond = Condition(120, 30)
    want = conditions.summary_of(cfg, cond, NUM)
    assert conditions.summary_of(cfg, cond, NUM, cache=True) == want
    for f in fresh.glob("cache.db*"):
        f.write_bytes(b"not a database" * 100)
    cache._open.clear()
    with pytest.warns(UserWarning, match="cannot be used"):
        assert conditions.summary_of(cfg, cond, NUM, cache=True) == want
    blocked = fresh.parent / "file"
    blocked.write_text("")
    monkeypatch.setenv(cache.CACHE_DIR_ENV, str(blocked / "cache"))  # under a file: cannot be created
    with pytest.warns(UserWarning, match="cannot be used"):
        assert conditions.summary_of(cfg, cond, NUM, cache=True) == want
    monkeypatch.setenv(cache.CACHE_SWITCH_ENV, "off")
    assert cache.store() is None


def test_the_cache_stays_within_its_size(fresh, monkeypatch):
    monkeypatch.setattr(cache, "SIZE_LIMIT_BYTES", 200_000)
    for i in range(2000):
        cache.put(cache.key("test", i), "x" * 1000)
    assert cache.store().volume() <= 1.1 * 200_000
    assert cache.get(cache.key("test", 1999)) == "x" * 1000  # the newest kept
