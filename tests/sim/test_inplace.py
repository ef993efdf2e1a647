"""where_into: the masked in-place update that the reset of done robots uses on every step."""

import torch

from torchloco.sim.inplace import where_into


def test_where_into_updates_the_masked_rows_in_place_and_leaves_the_others():
    target = torch.arange(12.0).reshape(4, 3)
    before, ptr = target.clone(), target.data_ptr()
    mask = torch.tensor([True, False, True, False])
    out = where_into(target, mask[:, None], torch.full((4, 3), -1.0))
    assert out.data_ptr() == ptr == target.data_ptr()  # no new tensor: the env's views stay valid
    assert torch.equal(target[mask], torch.full((2, 3), -1.0))
    assert torch.equal(target[~mask], before[~mask])
    counters = torch.arange(4)
    where_into(counters, mask, torch.tensor(9))  # a value broadcast to the target
    assert counters.tolist() == [9, 1, 9, 3]
