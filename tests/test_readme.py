"""The README's examples run as written."""
import re
from pathlib import Path

import matplotlib

matplotlib.use("Agg")


def test_readme_examples_run():
    text = (Path(__file__).parent.parent / "README.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, re.S)
    assert len(blocks) >= 5
    ns = {}
    for b in blocks:
        exec(compile(b, "README.md", "exec"), ns)
