"""Test-session setup shared by every test folder.

* ``tests/`` is on ``sys.path`` (pytest inserts a rootdir conftest's folder), so fixtures under
  ``tests/helpers`` import as ``helpers``.
* One intra-op thread: the tests use tiny tensors, and on a shared 2-core machine torch's thread
  pool oversubscribes the cores (measured: a 30-step PPO update took 7 s with the default threads
  under load, 0.3 s with one).
"""

import sys
from pathlib import Path

import torch

# explicit, so that ``import helpers`` keeps working even if tests/ becomes a package
if str(Path(__file__).resolve().parent) not in sys.path:
    sys.path.insert(0, str(Path(__file__).resolve().parent))

torch.set_num_threads(1)
