"""The code blocks of docs/extending.md run as written (their asserts are the checks)."""

from __future__ import annotations

import re
from pathlib import Path

DOC = Path(__file__).resolve().parents[1] / "docs" / "extending.md"


def test_every_code_block_of_the_extending_page_runs():
    blocks = re.findall(r"```python\n(.*?)```", DOC.read_text(encoding="utf-8"), re.S)
    assert len(blocks) >= 2
    namespace: dict = {}
    for block in blocks:  # later blocks use what earlier ones defined, as a reader would
        exec(compile(block, str(DOC), "exec"), namespace)  # noqa: S102
    assert namespace["tau_batch"].shape == (3, 2)
