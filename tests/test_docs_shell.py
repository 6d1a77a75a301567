"""Every ```bash block of the docs runs as written from a fresh clone, and writes only under build/.

Each document (``README.md`` and every ``docs/*.md``, found automatically) with
```bash blocks is run top to bottom in a copy of the tracked files (a fresh
clone) whose parent holds ``shared -> ../shared`` (so ``../shared/data`` is the
data, as beside a real clone); each block runs in one ``bash -euo pipefail``.
Afterwards no tracked file may have changed and no new file may lie outside
``build/``.

Rules the documents follow (stated in docs/usage.md):

* A block that installs (``pip install``) is skipped: the test already runs in
  the installed environment.
* A command too slow for the test carries a visible trailing comment
  ``# docs-test: COMMAND``: the test runs ``COMMAND`` (the same step, reduced,
  e.g. a smaller ``-k``) in its place.
* Documents that read ``../shared/data/<folder>`` skip, naming the folder, when it is missing.
"""

from __future__ import annotations

import hashlib
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
FENCE = re.compile(r"^```([^\n`]*)\n(.*?)^```[ \t]*$", re.DOTALL | re.MULTILINE)
REDUCED = re.compile(r"\s+#\s*docs-test:\s*(.+?)\s*$")


def documents():
    return [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]


def bash_blocks(path: Path) -> list:
    """The ```bash blocks of a document, in order (install blocks left out)."""
    out = []
    for info, code in FENCE.findall(path.read_text()):
        words = info.split()
        if words[:1] == ["bash"] and "pip install" not in code:
            out.append(code)
    return out


def for_the_test(code: str) -> str:
    """A block as the test runs it: ``# docs-test:`` replacements applied."""
    lines = []
    for line in code.splitlines():
        m = REDUCED.search(line)
        lines.append(m.group(1) if m else line)
    return "\n".join(lines) + "\n"


def _tracked_files() -> list:
    try:
        res = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, capture_output=True, check=True)
    except (OSError, subprocess.CalledProcessError):  # not a git checkout: everything but build outputs
        skip = {"build", ".venv", ".git", "__pycache__", ".pytest_cache"}
        return [
            p.relative_to(ROOT).as_posix()
            for p in ROOT.rglob("*")
            if p.is_file() and not skip & set(p.relative_to(ROOT).parts)
        ]
    return [f for f in res.stdout.decode().split("\0") if f and (ROOT / f).is_file()]


def _snapshot(root: Path) -> dict:
    """Path -> sha256 of every file outside build/."""
    out = {}
    for p in root.rglob("*"):
        rel = p.relative_to(root)
        if p.is_file() and rel.parts[0] != "build" and "__pycache__" not in rel.parts:
            out[rel.as_posix()] = hashlib.sha256(p.read_bytes()).hexdigest()
    return out


DOCS = [d for d in documents() if bash_blocks(d)]


def test_the_rules_are_found():
    """The shell blocks are found, and the reduced forms are visible in the documents themselves."""
    assert DOCS, "no ```bash blocks in the docs"
    assert "bash" in [info.split()[0] for info, _ in FENCE.findall((ROOT / "README.md").read_text()) if info]
    code = "a --x 1  # docs-test: a --x 0\nb\n"
    assert for_the_test(code) == "a --x 0\nb\n"


@pytest.mark.slow
@pytest.mark.spread
@pytest.mark.parametrize("doc", DOCS, ids=[d.relative_to(ROOT).as_posix() for d in DOCS])
def test_doc_shell_blocks_run_from_a_fresh_clone(doc, tmp_path):
    for folder in sorted(set(re.findall(r"\.\./shared/data/([A-Za-z0-9_.-]+)", "".join(bash_blocks(doc))))):
        if not (ROOT.parent / "shared" / "data" / folder).is_dir():
            pytest.skip(f"{doc.name} needs ../shared/data/{folder} (not found)")
    clone = tmp_path / "repo"
    for f in _tracked_files():
        (clone / f).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(ROOT / f, clone / f)
    (tmp_path / "shared").symlink_to(ROOT.parent / "shared")
    before = _snapshot(clone)
    env = dict(os.environ, PYTHONPATH=str(clone / "src"), MPLBACKEND="Agg")
    bindir = Path(sys.executable).parent  # the installed `shapediffs` and `python` first
    env["PATH"] = f"{bindir}{os.pathsep}{env.get('PATH', '')}"
    for i, code in enumerate(bash_blocks(doc), 1):
        script = for_the_test(code)
        res = subprocess.run(
            ["bash", "-euo", "pipefail", "-c", script],
            cwd=clone,
            env=env,
            capture_output=True,
            text=True,
            timeout=1200,
            check=False,
        )
        assert res.returncode == 0, (
            f"{doc.name}, bash block {i} failed (exit {res.returncode}):\n{script}\n"
            f"--- stderr ---\n{res.stderr[-4000:]}"
        )
    after = _snapshot(clone)
    changed = sorted(k for k in before if before[k] != after.get(k))
    created = sorted(set(after) - set(before))
    assert not changed and not created, (
        f"{doc.name}: its commands wrote outside build/: changed {changed[:5]}, created {created[:5]}"
    )
