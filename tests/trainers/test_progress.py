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
