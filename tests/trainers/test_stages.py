"""The stage registry: every registered stage has a module with ``run`` and a config, and only those."""

from pathlib import Path

import pytest

from torchloco.trainers import STAGES, get_stage

CONF = Path(__file__).resolve().parents[2] / "conf"


@pytest.mark.parametrize("name", sorted(STAGES))
def test_every_registered_stage_runs_something(name):
    assert callable(get_stage(name))


def test_the_registered_stages_are_the_configured_ones():
    assert sorted(STAGES) == sorted(p.stem for p in (CONF / "stage").glob("*.yaml"))


def test_an_unknown_stage_is_named():
    with pytest.raises(ValueError, match="unknown stage 'lifelong_typo'; expected one of"):
        get_stage("lifelong_typo")
