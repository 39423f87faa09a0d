"""Run every ``benchmarks/bench_*.py`` in turn and print its output (``make bench``).

Each benchmark is a script printing its own figures; this runner only sequences them (one at a
time: timings are meaningless when benchmarks compete for the cores), reports how long each
took, and exits non-zero if any failed.

Usage: ``python benchmarks/run_all.py [NAME_SUBSTRING ...]`` (only the matching benchmarks).
"""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent


def main(argv: list[str]) -> int:
    scripts = sorted(HERE.glob("bench_*.py"))
    if argv:
        scripts = [s for s in scripts if any(word in s.name for word in argv)]
    if not scripts:
        print("no benchmarks found" + (f" matching {argv}" if argv else ""), file=sys.stderr)
        return 1 if argv else 0
    failed = []
    for script in scripts:
        print(f"=== {script.name}", flush=True)
        start = time.perf_counter()
        done = subprocess.run([sys.executable, str(script)], cwd=HERE.parent, check=False)
        elapsed = time.perf_counter() - start
        status = "ok" if done.returncode == 0 else f"FAILED (exit {done.returncode})"
        print(f"=== {script.name}: {status} in {elapsed:.1f} s", flush=True)
        if done.returncode != 0:
            failed.append(script.name)
    if failed:
        print(f"failed benchmarks: {', '.join(failed)}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
