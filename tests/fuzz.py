"""The fuzzing run: every Hypothesis test of the suite with fresh random draws, for a budget.

The README's test command draws the same (derandomised) examples on every run; this
script draws new ones. It runs ``pytest -m hypothesis`` under the ``fuzz`` profile of
``tests/conftest.py`` (random seeds, 10 s per example, failures stored in
``.hypothesis/fuzz`` and replayed first on the next run) again and again with a new
seed each round until ``--minutes`` have passed, each test process limited to
``--memory`` GiB of address space above what it holds when the test starts
(``RLIMIT_AS``, set by the conftest before every test). It prints one line per round
and a summary table, and appends the table to ``--log`` (Markdown) with the command.

A failure prints Hypothesis's falsifying example and its reproduction blob; it becomes
an explicit ``@example`` (or a regression test) in the test it broke.

Usage::

    python tests/fuzz.py --minutes 30 --log results/fuzz/runs.md
    python tests/fuzz.py --minutes 5 -k lacam        # only tests matching an expression
"""

from __future__ import annotations

import argparse
import datetime as dt
import os
import re
import secrets
import shlex
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
#: Seconds a round may overrun the budget before it is killed (a hang, not a failure).
GRACE_S = 600
_COUNTS = re.compile(r"(\d+) passing, (\d+) failing, and (\d+) invalid test cases")
_FAILED = re.compile(r"^FAILED (\S+)", re.MULTILINE)


def run_round(seed: int, select: str | None, memory_gib: float, timeout: float) -> dict:
    """One pytest run of every Hypothesis test with ``seed``; its counts and failures."""
    cmd = [
        sys.executable,
        "-m",
        "pytest",
        "-m",
        "hypothesis",
        "-p",
        "no:cacheprovider",
        "-q",
        "-rf",
        f"--hypothesis-seed={seed}",
        "--hypothesis-show-statistics",
    ]
    if select:
        cmd += ["-k", select]
    env = {**os.environ, "FILMPLAN_HYPOTHESIS": "fuzz", "FILMPLAN_FUZZ_MEMORY_GIB": str(memory_gib)}
    t0 = time.monotonic()
    try:
        out = subprocess.run(
            cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=timeout
        ).stdout
        hung = False
    except subprocess.TimeoutExpired as exc:
        out = exc.stdout.decode() if isinstance(exc.stdout, bytes) else (exc.stdout or "")
        hung = True
    counts = [tuple(int(x) for x in m) for m in _COUNTS.findall(out)]
    return {
        "seed": seed,
        "seconds": time.monotonic() - t0,
        "examples": sum(p + f for p, f, _ in counts),
        "failed": sorted(set(_FAILED.findall(out))) + (["<round timed out>"] if hung else []),
        "output": out,
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, required=True, help="budget [min]")
    ap.add_argument("-k", dest="select", help="pytest -k expression (default: all)")
    ap.add_argument("--memory", type=float, default=1.0, help="GiB per test (default 1)")
    ap.add_argument("--log", type=Path, help="Markdown file the summary is appended to")
    args = ap.parse_args(argv)
    deadline = time.monotonic() + 60 * args.minutes
    rounds = []
    while time.monotonic() < deadline:
        seed = secrets.randbelow(2**32)
        left = deadline - time.monotonic()
        r = run_round(seed, args.select, args.memory, left + GRACE_S)
        rounds.append(r)
        status = "ok" if not r["failed"] else "FAILED " + " ".join(r["failed"])
        print(
            f"round {len(rounds)}: seed {seed}, {r['examples']} examples, "
            f"{r['seconds']:.0f} s, {status}",
            flush=True,
        )
        if r["failed"]:
            print(r["output"][-20000:], flush=True)
    spent = sum(r["seconds"] for r in rounds) / 60
    drawn = sum(r["examples"] for r in rounds)
    failures = sorted({f for r in rounds for f in r["failed"]})
    cmd = "python tests/fuzz.py " + shlex.join(argv if argv is not None else sys.argv[1:])
    commit = subprocess.run(
        ["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True
    ).stdout.strip()
    table = (
        f"\n## {dt.date.today().isoformat()}, commit {commit or '?'}\n\n"
        f"Made by `{cmd}`.\n\n"
        "| minutes | rounds | examples drawn | failing tests |\n|---|---|---|---|\n"
        f"| {spent:.1f} | {len(rounds)} | {drawn} | {', '.join(failures) or 'none'} |\n"
    )
    print(table)
    if args.log:
        args.log.parent.mkdir(parents=True, exist_ok=True)
        with args.log.open("a") as f:
            f.write(table)
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
