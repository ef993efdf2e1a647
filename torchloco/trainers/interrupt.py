"""Ctrl-C that always stops a training loop.

Python raises ``KeyboardInterrupt`` wherever the main thread is when SIGINT arrives. Inside a finaliser
(a ``__del__`` or a weakref callback that the garbage collector runs) that exception is printed as
"Exception ignored" and dropped, and the loop would go on training. :func:`install` keeps the usual
behaviour and also records the signal; the training loops (PPO, adaptation, CMS, collect) call
:func:`check` once per iteration (a step of the collect loop, an epoch of the CMS one), which raises it
again there. ``recipes/train.py`` and ``recipes/table1.py`` install it; a loop run without it (a user's own
script) checks nothing.
"""

from __future__ import annotations

import signal
import threading
from typing import Any

_pending = False


def _on_sigint(signum: int, frame: Any) -> None:
    global _pending
    _pending = True
    raise KeyboardInterrupt


def install() -> None:
    """Handle SIGINT as Python does, and remember it for :func:`check` (main thread only: a no-op elsewhere)."""
    global _pending
    _pending = False
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, _on_sigint)


def check() -> None:
    """Raise ``KeyboardInterrupt`` if a SIGINT arrived since :func:`install`, even one whose exception was dropped."""
    if _pending:
        raise KeyboardInterrupt
