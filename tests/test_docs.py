"""The documentation's examples run as written."""

import re
from pathlib import Path

import pytest

DOCS = Path(__file__).resolve().parent.parent / "docs"


def _blocks(name):
    text = (DOCS / name).read_text()
    return re.findall(r"```python\n(.*?)```", text, flags=re.S)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["usage.md", "applications.md"])
def test_doc_examples_run(name, tmp_path, monkeypatch):
    blocks = _blocks(name)
    assert blocks, f"no python examples in docs/{name}"
    monkeypatch.chdir(tmp_path)
    namespace = {}
    for i, code in enumerate(blocks):
        try:
            exec(compile(code, f"docs/{name} block {i + 1}", "exec"), namespace)
        except Exception as exc:  # pragma: no cover - message for the failing block
            raise AssertionError(f"docs/{name} example {i + 1} failed: {exc!r}\n{code}") from exc
