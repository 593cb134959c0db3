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
print("| module | mutants | killed | timeout | survived | not run | surviving of those run |")
print("|---|---|---|---|---|---|---|")


def row(name: str, c: collections.Counter) -> str:
    # a mutant that crashes the tests is caught too: mutmut says "segfault" for SIGSEGV and
    # SIGKILL, "suspicious" for any other unexpected exit (here SIGABRT)
    killed = c["killed"] + c["segfault"] + c["suspicious"]
    run = killed + c["timeout"] + c["survived"]
    share = f"{100 * c['survived'] / run:.1f}%" if run else "—"
    cells = (sum(c.values()), killed, c["timeout"], c["survived"], sum(c.values()) - run)
    return f"| {name} | " + " | ".join(map(str, cells)) + f" | {share} |"


total = collections.Counter()
for module, c in sorted(verdicts.items()):
    total.update(c)
    print(row(module, c))
print(row("all", total))
print("\nsurvivors:", *survivors, sep="\n  ")
