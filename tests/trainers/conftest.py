"""Fixtures shared by the closed-loop stage tests (lifelong, prism)."""

import pytest


@pytest.fixture(scope="session")
def lookahead_g0(tmp_path_factory):
    """A lookahead policy (untrained, privileged) behind a g_0 trained for one DAgger iteration: the policy a
    vision system is built on."""
    from helpers.deployed import lookahead_teacher, train_g0

    d = tmp_path_factory.mktemp("lookahead_g0")
    return train_g0(d / "adaptation", teacher=str(lookahead_teacher(d / "lookahead.pt")), iterations=1)["checkpoint"]
