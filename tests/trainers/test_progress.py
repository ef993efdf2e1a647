"""Per-batch training statistics."""

import pytest
import torch
from tensordict import TensorDict

from torchloco import keys
from torchloco.trainers.progress import fall_causes


def test_fall_causes_are_shares_of_the_episodes_that_ended():
    yaw, pitch = (1 << keys.TERMINATION_CAUSES.index(n) for n in ("yaw", "pitch"))
    done = torch.zeros(2, 5, 1, dtype=torch.bool)
    cause = torch.zeros(2, 5, 1, dtype=torch.long)
    done[0, 1] = done[0, 4] = done[1, 2] = done[1, 3] = True  # four episodes ended
    cause[0, 1] = yaw
    cause[1, 2] = yaw | pitch  # two rules on the same step
    # [1, 3] and [0, 4] end by truncation: no cause
    batch = TensorDict({"next": {keys.DONE: done, keys.TERMINATION_CAUSE: cause}}, [2, 5])
    shares = fall_causes(batch)
    assert shares["fall_causes/yaw"] == pytest.approx(0.5)
    assert shares["fall_causes/pitch"] == pytest.approx(0.25)
    assert shares["fall_causes/roll"] == 0.0
    assert (
        fall_causes(
            TensorDict(
                {"next": {keys.DONE: torch.zeros(2, 5, 1, dtype=torch.bool), keys.TERMINATION_CAUSE: cause}}, [2, 5]
            )
        )
        == {}
    )


def test_dropped_contacts_are_logged_every_line_and_said_once():
    from types import SimpleNamespace

    from torchloco.trainers.progress import note_physics_overflow

    collection = SimpleNamespace(has_physics_overflow=True, physics_overflow=lambda: 0.01)
    said, last = [], {}
    assert note_physics_overflow(collection, last, False, said.append) is True
    assert last["physics_overflow"] == 0.01 and "1.00% of robot-substeps" in said[0]
    assert note_physics_overflow(collection, {}, True, said.append) is True and len(said) == 1
    quiet = SimpleNamespace(has_physics_overflow=False)
    assert note_physics_overflow(quiet, last := {}, False, said.append) is False and last == {}


def test_recent_episodes_span_an_episode_so_bursts_of_time_outs_do_not_read_as_all_falls():
    """Robots that start together time out together: 4 robots, 24 steps an iteration, 48-step episodes.
    Between the bursts only the one robot that falls ends an episode; one iteration would say 100%."""
    from torchloco.trainers.progress import EpisodeStats, RecentEpisodes

    recent = RecentEpisodes()
    fall = EpisodeStats([1.0], [10], [True])
    burst = EpisodeStats([5.0, 5.0, 5.0], [48, 48, 48], [False, False, False])
    shares = []
    for ep in (fall, burst, fall, burst, fall):
        recent.add(ep, steps=24)
        shares.append(recent.stats().fall_rate())
    assert shares[0] == 1.0  # only a fall seen yet: the window is one iteration
    assert recent.window == 2  # 48-step episodes over 24-step iterations
    assert shares[1:] == [0.25, 0.25, 0.25, 0.25]  # one fall in four episodes, whatever the iteration
    assert recent.stats().count == 4 and recent.stats().mean_length() == (10 + 3 * 48) / 4
    assert RecentEpisodes().stats().count == 0  # nothing added: NaN shares, as for an empty batch


def test_the_tracker_feeds_its_recent_episodes_with_each_batch():
    """2 robots, 3 steps a batch: robot 0 falls at its 2nd step, robot 1 times out at its 6th (the 2nd batch)."""
    from torchloco.trainers.progress import EpisodeTracker

    def batch(done_at, term_at):
        done = torch.zeros(2, 3, 1, dtype=torch.bool)
        term = torch.zeros(2, 3, 1, dtype=torch.bool)
        for r, t in done_at:
            done[r, t] = True
        for r, t in term_at:
            term[r, t] = True
        reward = torch.ones(2, 3, 1)
        return TensorDict({"next": {keys.DONE: done, keys.TERMINATED: term, keys.REWARD: reward}}, [2, 3])

    tracker = EpisodeTracker()
    first = tracker.update(batch([(0, 1)], [(0, 1)]))
    assert first.fall_rate() == 1.0 and tracker.recent.stats().count == 1
    second = tracker.update(batch([(1, 2)], []))
    assert second.fall_rate() == 0.0 and second.lengths == [6]
    assert tracker.recent.window == 2 and tracker.recent.stats().fall_rate() == 0.5  # both batches: 1 fall in 2
