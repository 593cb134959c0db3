"""``make mutants``, second run: the numba kernels of ``act2comm/schemes/kernels.py``.

mutmut cannot reach them as they are: it leaves every decorated function alone (its
trampoline, which picks the mutant to run, would sit under the decorator), and numba could
not compile the trampoline anyway. So the kernels are mutated as the Python functions numba
compiles. This stages a copy of the checkout in ``mutants-kernels/`` whose kernels.py has its
``@njit(...)`` lines removed, and runs mutmut there with ``NUMBA_DISABLE_JIT=1``, numba's own
switch under which ``njit`` hands back the Python function: the stripped copy runs the same
code the decorated one runs, uncompiled (``prange`` is ``range``). The staged pyproject.toml
loses its ``[tool.mutmut]`` so that mutmut reads ``.ci/mutants_kernels.cfg`` (the staged
setup.cfg): kernels.py alone, against the tests that compare the kernels with their tensor
references, less those marked ``compiled`` (minutes each uncompiled). Then the table.
"""

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
STAGE = ROOT / "mutants-kernels"
KERNELS = Path("act2comm/schemes/kernels.py")

shutil.rmtree(STAGE, ignore_errors=True)
STAGE.mkdir()
ignore = shutil.ignore_patterns("__pycache__", "*.egg-info")
for name in ("act2comm", "conf", "tests"):
    shutil.copytree(ROOT / name, STAGE / name, ignore=ignore)
for name in ("train.py", "evaluate.py"):
    shutil.copy(ROOT / name, STAGE / name)
source = (ROOT / KERNELS).read_text()
stripped = re.sub(r"^@njit\(.*\)\n", "", source, flags=re.M)
if stripped.count("\ndef ") != source.count("\ndef ") or "@njit" in stripped:
    sys.exit(f"error: {KERNELS}: every kernel's decorator must be one `@njit(...)` line")
(STAGE / KERNELS).write_text(stripped)
pyproject = (ROOT / "pyproject.toml").read_text()
(STAGE / "pyproject.toml").write_text(
    re.sub(r"^\[tool\.mutmut\].*?(?=^\[|\Z)", "", pyproject, flags=re.M | re.S)
)
shutil.copy(ROOT / ".ci/mutants_kernels.cfg", STAGE / "setup.cfg")

mutmut = Path(sys.executable).parent / "mutmut"
env = dict(os.environ, NUMBA_DISABLE_JIT="1", OMP_NUM_THREADS="1")
subprocess.run([str(mutmut), "run", "--max-children", "2"], cwd=STAGE, env=env)
subprocess.run([sys.executable, str(ROOT / ".ci/mutants_table.py")], cwd=STAGE, check=True)
