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


def test_readme_example_runs_on_meshes_that_differ_with_the_map_of_match(tmp_path, monkeypatch):
    """The README's Python example, on two generated meshes of different tessellations, with the
    map it says how to get: `shapediffs match base.off pose.off --out pose_to_base.txt`."""
    import numpy as np
    from click.testing import CliRunner

    from shapediffs import save_mesh
    from shapediffs.cli import main
    from shapediffs.datasets import sphere_bumps

    text = (DOCS.parent / "README.md").read_text()
    code = text[text.index("## Use it on your own meshes") :]
    (block,) = re.findall(r"```python\n(.*?)```", code[: code.index("\nMore:")], flags=re.S)
    monkeypatch.chdir(tmp_path)
    base, pose = sphere_bumps(2, subdivisions=2).meshes[0], sphere_bumps(2, subdivisions=3).meshes[3]
    save_mesh(base, "base.off")
    save_mesh(pose, "pose.off")
    r = CliRunner().invoke(main, ["match", "base.off", "pose.off", "--out", "pose_to_base.txt", "-q"])
    assert r.exit_code == 0, r.output
    namespace = {}
    exec(compile(block, "README.md example", "exec"), namespace)
    V, R = namespace["V"], namespace["R"]
    assert V.dense.shape == R.dense.shape == (64, 64)
    assert namespace["F"].shape == (192, 64) and np.isfinite(V.dense).all()


def test_readme_test_command_is_what_ci_runs():
    """`.ci/run` ends with the README's install-and-test command, word for word, and that command
    runs the tests on worker processes (pytest-xdist, which the `test` extra installs)."""
    root = DOCS.parent
    readme = root / "README.md"
    (command,) = [
        line
        for block in re.findall(r"```bash\n(.*?)```", readme.read_text(), flags=re.S)
        for line in block.splitlines()
        if "pip install" in line and "pytest" in line
    ]
    ci = [line for line in (root / ".ci" / "run").read_text().splitlines() if line.strip()]
    assert ci[-1] == command, f".ci/run's last line differs from the README's test command:\n{ci[-1]}\n{command}"
    assert " -n 2 --dist loadgroup" in command and "pytest-xdist" in (root / "pyproject.toml").read_text()
