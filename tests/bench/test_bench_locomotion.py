"""bench/locomotion_env.py measures what it says: the real loop's generations, replays that
move the same bodies, and parity figures from real rollouts."""

from __future__ import annotations

import pytest
from helpers import load_bench

pytest.importorskip("pybullet")


@pytest.fixture(scope="module")
def bench():
    return load_bench("locomotion_env.py")


def test_a_generation_round_times_the_physics_inside_the_real_loop(bench):
    row = bench.generation_round("hopper.ini", 1)
    assert len(row["per_generation_share"]) == 1
    assert 0.0 < row["physics_share"] < 1.0
    # 48 candidates x 3 episodes + 3 post-evaluation episodes, each at least one step
    assert row["steps"] >= 147 and row["physics_us_per_step"] > 0.0
    # one generation: the first save follows it, outside the timed interval
    assert row["save_share"] == 0.0
    two = bench.generation_round("hopper.ini", 2)  # the first save falls inside
    assert len(two["per_generation_share"]) == 2 and 0.0 < two["save_share"] < 1.0


def test_recorded_episodes_replay_on_the_same_trajectories(bench):
    cls, episodes = bench.record_generation("hopper.ini")
    assert len(episodes) == 48 * 3 + 3
    short = episodes[:20]
    row = bench.env_vs_physics_round(cls, short)
    assert row["same_trajectories"]
    assert row["steps"] == sum(len(actions) for _, actions in short)
    assert row["ratio"] > 0.0 and row["api_floor_ratio"] > 0.0


def test_the_required_calls_floor_replays_the_recorded_steps(bench):
    _, episodes = bench.record_generation("hopper.ini")
    short = episodes[:10]
    row = bench.required_calls_round("hopper.ini", short)
    assert row["steps"] == sum(len(actions) for _, actions in short)
    assert 0.0 < row["physics_share"] < 1.0 and row["other_us_per_step"] > 0.0


def test_parity_reports_differences_of_real_rollouts(bench):
    result = bench.parity(40, 40)
    for robot in ("HalfCheetah", "Hopper"):
        row = result[robot]
        assert row["steps"] >= 40
        assert row["max_abs_obs"] == row["max_abs_reward"] == 0.0
        assert row["termination_mismatches"] == 0
