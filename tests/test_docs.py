"""Every ```python block of README.md and docs/*.md runs, so the documentation stays true. The blocks
of one page run in order in one namespace, as a reader would type them."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
DOCS = ROOT / "docs"
BLOCK = re.compile(r"^```python\n(.*?)^```", re.MULTILINE | re.DOTALL)
PAGES = [ROOT / "README.md", *sorted(DOCS.glob("*.md"))]


def test_the_docs_are_found() -> None:
    assert PAGES, f"no pages under {DOCS}"


@pytest.mark.parametrize("page", PAGES, ids=[p.name for p in PAGES])
def test_python_examples_run(page: Path) -> None:
    text = page.read_text(encoding="utf-8")
    namespace: dict[str, object] = {"__name__": f"docs.{page.stem}"}
    for match in BLOCK.finditer(text):
        # Padded so that a traceback names the line of the page itself.
        first_line = text.count("\n", 0, match.start(1))
        exec(compile("\n" * first_line + match.group(1), str(page), "exec"), namespace)
