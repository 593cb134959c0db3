"""The table of ``make mutants``: mutmut's verdicts grouped by module, then the survivors.

Reads ``mutmut results --all true`` (lines ``    act2comm.channel.x_f__mutmut_3: killed``)."""

import collections
import subprocess
import sys
from pathlib import Path

mutmut = Path(sys.executable).parent / "mutmut"
lines = subprocess.run(
    [str(mutmut), "results", "--all", "true"], capture_output=True, text=True, check=True
).stdout.splitlines()
verdicts = collections.defaultdict(collections.Counter)
survivors = []
for line in lines:
    name, _, status = line.strip().rpartition(": ")
    if not name.startswith("act2comm."):
        continue
    module = name.split(".x", 1)[0].split(".x_", 1)[0]
    verdicts[module][status] += 1
    if status == "survived":
        survivors.append(name)
print("| module | mutants | killed | survived | timeout | other | surviving |")
print("|---|---|---|---|---|---|---|")
total = collections.Counter()
for module, c in sorted(verdicts.items()):
    n = sum(c.values())
    other = n - c["killed"] - c["survived"] - c["timeout"]
    total.update(c)
    row = f"| {module} | {n} | {c['killed']} | {c['survived']} | {c['timeout']} | {other} |"
    print(f"{row} {100 * c['survived'] / n:.1f}% |")
n = sum(total.values())
if n:
    other = n - total["killed"] - total["survived"] - total["timeout"]
    row = f"| all | {n} | {total['killed']} | {total['survived']} | {total['timeout']} | {other} |"
    print(f"{row} {100 * total['survived'] / n:.1f}% |")
print("\nsurvivors:", *survivors, sep="\n  ")
