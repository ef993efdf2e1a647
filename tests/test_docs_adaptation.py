"""Runs the code of docs/adaptation.md ("In your own loop") as written, on the real env."""

import re
from pathlib import Path

DOC = Path(__file__).resolve().parents[1] / "docs" / "adaptation.md"


def test_own_loop_block_runs(capsys):
    blocks = re.findall(r"```python\n(.*?)```", DOC.read_text(), flags=re.S)
    assert len(blocks) == 1, f"expected one python block in {DOC}, found {len(blocks)}"
    namespace: dict = {}
    exec(compile(blocks[0], str(DOC), "exec"), namespace)
    out = capsys.readouterr().out
    assert "['proprio', 'proprio_history']" in out and "[4, 10, 50, 42]" in out
    assert namespace["env"].is_closed
