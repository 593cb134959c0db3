"""Replay the Dockerfile's build steps without a Docker engine (none runs on our machines).

    python .ci/docker_steps.py [--build-arg NAME=VALUE ...] [--keep DIR]

ARG, ENV, WORKDIR, COPY and RUN are executed in order in a scratch root: WORKDIR and COPY
paths land under it, sources come from the build context filtered by .dockerignore, RUN lines
run in bash with a fresh virtual environment's ``bin`` first on PATH (standing in for the
image's Python; system commands -- users, ownership, apt -- are shown, not run). CMD then
runs as a smoke test, followed, from a folder outside the build, by the theory CLI, a
random-code evaluation, two training iterations and the evaluation of that run and of a zoo
checkpoint, as the image would run them. FROM and USER are checked for form only. Not
verified: the base image itself, file ownership and the non-root user at run time.
"""

from __future__ import annotations

import argparse
import fnmatch
import json
import os
import shlex
import shutil
import subprocess
import sys
import tempfile
import venv
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def instructions(text: str) -> list[tuple[str, str]]:
    """(INSTRUCTION, argument) pairs, continuation lines joined, comments dropped."""
    out, pending = [], ""
    for line in text.splitlines():
        if not pending and (not line.strip() or line.lstrip().startswith("#")):
            continue
        pending += line.rstrip()
        if pending.endswith("\\"):
            pending = pending[:-1] + " "
            continue
        word, _, rest = pending.strip().partition(" ")
        out.append((word.upper(), rest.strip()))
        pending = ""
    return out


def ignored(path: Path, patterns: list[str]) -> bool:
    """.dockerignore semantics for our patterns: a path is out when it or a folder above it
    matches, relative to the context root; ``**/name`` matches at any depth."""
    parts = path.relative_to(ROOT).parts
    for i in range(1, len(parts) + 1):
        prefix = "/".join(parts[:i])
        for pattern in patterns:
            if fnmatch.fnmatch(prefix, pattern) or (
                pattern.startswith("**/") and fnmatch.fnmatch(parts[i - 1], pattern[3:])
            ):
                return True
    return False


def copy(sources: list[str], dest: str, workdir: Path, patterns: list[str]) -> None:
    """COPY: a folder's contents go into ``dest``; files into ``dest/`` or onto ``dest``."""
    target = workdir / dest
    for src in sources:
        path = ROOT / src
        if not path.exists() or ignored(path, patterns):
            sys.exit(f"error: COPY {src}: not in the build context")
        if path.is_dir():
            skip = lambda d, names: [n for n in names if ignored(Path(d) / n, patterns)]  # noqa: E731
            shutil.copytree(path, target, ignore=skip, dirs_exist_ok=True)
        else:
            into = dest.endswith("/") or target.is_dir()
            shutil.copy2(path, target / path.name if into else target)


SYSTEM = ("useradd", "groupadd", "chown", "apt-get")  # need the image's root: not replayed


def host_part(command: str) -> str:
    """A RUN line without its ``&&``-joined system commands (users, ownership, packages)."""
    parts = [p.strip() for p in command.split("&&")]
    kept = [p for p in parts if p.split()[0] not in SYSTEM]
    for p in parts:
        if p not in kept:
            print(f"    (not replayed: {p})")
    return " && ".join(kept) or "true"


def main() -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("--build-arg", action="append", default=[])
    parser.add_argument("--keep", help="build in this folder and keep it")
    args = parser.parse_args()
    overrides = dict(a.split("=", 1) for a in args.build_arg)
    patterns = [p.strip() for p in (ROOT / ".dockerignore").read_text().splitlines() if p.strip()]
    scratch = Path(args.keep or tempfile.mkdtemp(prefix="docker-steps-"))
    scratch.mkdir(parents=True, exist_ok=True)
    python = scratch / "python"
    venv.create(python, with_pip=True)
    env = dict(os.environ, PATH=f"{python / 'bin'}:{os.environ['PATH']}")
    env.pop("VIRTUAL_ENV", None)
    workdir, cmd = scratch, None
    for word, arg in instructions((ROOT / "Dockerfile").read_text()):
        print(f"--- {word} {arg}", flush=True)
        if word == "FROM":
            assert ":" in arg and "latest" not in arg, "the base image must be pinned"
        elif word == "ARG":
            name, _, default = arg.partition("=")
            env[name] = overrides.get(name, default)
        elif word == "ENV":
            env.update(dict(item.split("=", 1) for item in shlex.split(arg)))
        elif word == "WORKDIR":
            workdir = scratch / arg.lstrip("/")
            workdir.mkdir(parents=True, exist_ok=True)
        elif word == "COPY":
            *sources, dest = shlex.split(arg)
            copy(sources, dest, workdir, patterns)
        elif word == "RUN":
            arg = host_part(arg)
            subprocess.run(
                ["bash", "-euo", "pipefail", "-c", arg], cwd=workdir, env=env, check=True
            )
        elif word == "CMD":
            cmd = json.loads(arg)
        elif word != "USER":
            sys.exit(f"error: unsupported instruction {word}")
    elsewhere = scratch / "elsewhere"  # the installed package alone: no source tree here
    elsewhere.mkdir()
    zoo = ROOT / "checkpoints" / "wheel_r13" / "last.ckpt"  # mounted, as in the image
    smoke = [
        cmd,
        ["act2comm", "capacity", "--env", "erratic_robot", "--min-reward", "0.45"],
        ["act2comm-evaluate", "scheme=random_code", "code.k=6", "n_messages=200",
         "batch_size=200", "hydra.run.dir=smoke/random"],
        ["act2comm-train", "+experiment=wheel", "iterations=2", "val_every=2",
         "data.batch_size=64", "trainer.threads=1", "hydra.run.dir=smoke/run"],
        ["act2comm-evaluate", "ckpt_path=smoke/run/checkpoints/last.ckpt", "n_messages=64",
         "hydra.run.dir=smoke/eval"],
        ["act2comm", "evaluate", f"ckpt_path={zoo}", "n_messages=512", "hydra.run.dir=smoke/zoo"],
    ]  # fmt: skip
    for command in smoke:
        print(f"--- smoke: {' '.join(command)}", flush=True)
        subprocess.run(command, cwd=elsewhere, env=env, check=True)
    if not args.keep:
        shutil.rmtree(scratch)
    print("docker steps: ok")
    return 0


if __name__ == "__main__":
    sys.exit(main())
