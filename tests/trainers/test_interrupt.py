"""One Ctrl-C stops a training run even when Python drops its KeyboardInterrupt: a SIGINT that lands in a
finaliser (a __del__ run by the garbage collector) is printed as "Exception ignored" and lost; the
handler that recipes/train.py installs records it, and the PPO loop raises it at its next iteration."""

import gc
import os
import signal

import pytest

from torchloco.trainers import interrupt
from torchloco.trainers.ppo import PPOTrainer

from test_ppo import FNS, make_cfg


class SignalInFinaliser:
    def __del__(self):
        os.kill(os.getpid(), signal.SIGINT)  # the handler runs here, inside the finaliser


@pytest.fixture
def installed():
    before = signal.getsignal(signal.SIGINT)
    interrupt.install()
    yield
    signal.signal(signal.SIGINT, before)
    interrupt._pending = False


def test_a_sigint_dropped_in_a_finaliser_is_raised_at_the_next_check(installed):
    interrupt.check()  # nothing pending
    obj = SignalInFinaliser()
    del obj  # Python prints "Exception ignored in ... KeyboardInterrupt" and goes on
    gc.collect()
    with pytest.raises(KeyboardInterrupt):
        interrupt.check()


def test_the_ppo_loop_stops_at_its_next_iteration(installed, tmp_path):
    trainer = PPOTrainer(make_cfg(tmp_path, iterations=5, loggers=[], export=False), env_fns=FNS, log_fn=lambda s: None)
    try:
        SignalInFinaliser()  # dropped at once: no exception reaches this test
        with pytest.raises(KeyboardInterrupt):
            trainer.train()
        assert trainer.iteration == 0  # not one batch trained after the signal
    finally:
        trainer.close()
