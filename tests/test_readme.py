"""Every ```python block of README.md runs as written, on its own.

Each block is a standalone script: it runs in a fresh interpreter (JAX on the CPU, XLA and OpenBLAS
single-threaded as the README recommends on shared CPUs) in an empty temporary working directory, where it may
write files. A block that needs names or files from another block is a README bug: the reader copies one block.
The ```bash blocks are not run here (the quick start is tested with the command line).
"""

import os
import pathlib
import re
import subprocess
import sys

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
TIMEOUT_S = 300  # per block; together they take well under two minutes on two CPU cores


def python_blocks(text: str) -> list[tuple[int, str]]:
    """`(line number, code)` of every fenced ```python block (the fence at the start of a line)."""
    blocks = []
    for m in re.finditer(r"^```python[ \t]*\n(.*?)^```[ \t]*$", text, flags=re.S | re.M):
        blocks.append((text.count("\n", 0, m.start()) + 1, m.group(1)))
    return blocks


BLOCKS = python_blocks(README.read_text(encoding="utf-8"))


def test_readme_has_python_blocks():
    assert len(BLOCKS) >= 4


@pytest.mark.parametrize(("line", "code"), BLOCKS, ids=[f"README.md:{line}" for line, _ in BLOCKS])
def test_readme_block_runs_standalone(line, code, tmp_path):
    script = tmp_path / "block.py"
    script.write_text(code, encoding="utf-8")
    env = dict(os.environ)
    env.update(
        JAX_PLATFORMS="cpu",
        MPLBACKEND="Agg",
        OPENBLAS_NUM_THREADS="1",
        XLA_FLAGS="--xla_cpu_multi_thread_eigen=false",
        PYTHONPATH=os.pathsep.join([str(ROOT), env.get("PYTHONPATH", "")]).rstrip(os.pathsep),
    )
    env.pop("JAX_ENABLE_X64", None)  # the block enables float64 itself when it needs it
    work = tmp_path / "work"
    work.mkdir()
    proc = subprocess.run(
        [sys.executable, str(script)], cwd=work, env=env, capture_output=True, text=True, timeout=TIMEOUT_S
    )
    assert proc.returncode == 0, (
        f"README.md block at line {line} failed (exit {proc.returncode}):\n{code}\n"
        f"--- stdout ---\n{proc.stdout[-4000:]}\n--- stderr ---\n{proc.stderr[-8000:]}"
    )
