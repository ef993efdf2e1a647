"""The GPU goal's verdict over evaluation summaries (torchloco.eval.goal)."""

import pytest

from torchloco.eval.goal import goal_verdict, walks


def flat(v, seed, success, error=0.07):
    return {
        "checkpoint": "p.pt",
        "success_rate": success,
        "vx_error": error,
        "settings": {"seed": seed, "command": [v, 0.0]},
        "terrain": {"name": None, "mix": {"flat": 1.0}},
    }


def stairs(seed, climbing, success=0.9, risers=(0.10, 0.17), kinds=("stairs_up", "stairs_down")):
    return {
        "checkpoint": "p.pt",
        "success_rate": success,
        "success_rate_climbing": climbing,
        "vx_error": 0.2,
        "settings": {"seed": seed, "command": None},
        "terrain": {"name": "stairs", "mix": {k: 1.0 for k in kinds}, "step_height": list(risers)},
    }


def passing():
    return [flat(v, 0, 0.97) for v in (0.35, 0.45, 0.55)] + [stairs(s, 0.65) for s in range(5)]


def test_met_when_every_evaluation_is_over_its_line():
    verdict = goal_verdict(passing())
    assert verdict.met and verdict.misses() == []
    assert verdict.to_dict()["met"] is True


def test_one_seed_below_the_stairs_line_fails_the_goal():
    verdict = goal_verdict(passing()[:-1] + [stairs(4, 0.59)])
    assert verdict.flat_met and not verdict.stairs_met and not verdict.met
    assert verdict.misses() == ["stairs seed 4: 59%"]


def test_stairs_are_judged_by_climbing_success_not_success():
    verdict = goal_verdict(passing()[:-1] + [stairs(4, 0.40, success=0.90)])
    assert not verdict.stairs_met


def test_flat_needs_both_success_and_tracking():
    slow = goal_verdict(passing()[1:] + [flat(0.35, 0, 0.99, error=0.12)])
    assert not slow.flat_met and slow.misses() == ["flat 0.35 m/s seed 0: 99% (error 0.120 m/s)"]
    falls = goal_verdict(passing()[1:] + [flat(0.35, 0, 0.94)])
    assert not falls.flat_met


def test_rates_exactly_on_the_line_pass_as_float32_reads_them():
    # 95 of 100 and 60 of 100 episodes, as evaluate.py writes them (float32 -> JSON)
    verdict = goal_verdict(
        [flat(v, 0, 0.949999988079071) for v in (0.35, 0.45, 0.55)]
        + [stairs(s, 0.6000000238418579 if s else 0.5999999940395355) for s in range(5)]
    )
    assert verdict.met, verdict.misses()


def test_a_missing_line_is_not_met():
    verdict = goal_verdict([stairs(s, 0.9) for s in range(5)])
    assert not verdict.met and "no flat-ground evaluation" in verdict.misses()


def test_flat_ground_needs_every_goal_speed_on_every_flat_seed():
    verdict = goal_verdict(passing() + [flat(0.55, 1, 0.99)])
    assert not verdict.flat_met
    assert verdict.misses() == ["flat seed 1: 0.35, 0.45 m/s not evaluated"]


def test_other_evaluations_are_refused():
    with pytest.raises(ValueError, match="risers"):
        goal_verdict([stairs(0, 0.9, risers=(0.05, 0.075))])
    with pytest.raises(ValueError, match="both stairs_up and stairs_down"):
        goal_verdict([stairs(0, 0.9, kinds=("stairs_down",))])
    with pytest.raises(ValueError, match="neither"):
        goal_verdict(
            [
                {
                    "checkpoint": "p.pt",
                    "settings": {"seed": 0, "command": None},
                    "terrain": {"name": None, "mix": {"flat": 1.0}},
                    "success_rate": 1.0,
                }
            ]
        )


def test_a_second_evaluation_of_the_same_speed_and_seed_is_refused():
    # otherwise the later line would silently replace a failing one
    with pytest.raises(ValueError, match="second flat-ground evaluation at 0.35 m/s on seed 0"):
        goal_verdict(passing() + [flat(0.35, 0, 0.50)])
    with pytest.raises(ValueError, match="second stairs evaluation on seed 4"):
        goal_verdict(passing() + [stairs(4, 0.10)])


def test_a_policy_that_stands_still_does_not_walk():
    """time_to_walk's criterion: a standing policy never falls (100% success) but tracks none of its 0.45 m/s."""
    assert not walks(1.0, 0.450)
    assert not walks(1.0, None)
    assert not walks(0.94, 0.05)
    assert walks(0.949999988, 0.1467)  # 95 of 100 episodes, as a float32 fraction arrives
