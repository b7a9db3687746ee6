"""The atlas command line: run, test, bench, analyze, replay, mc."""
from __future__ import annotations

import argparse
import os
import subprocess
import sys


def cmd_test(argv: list[str]) -> int:
    root = os.environ.get("ATLAS_ROOT", os.getcwd())
    args = argv or ["tests"]
    return subprocess.call([sys.executable, "-m", "pytest", *args], cwd=root)


def cmd_python(argv: list[str]) -> int:
    os.execv(sys.executable, [sys.executable, *argv])


COMMANDS = {"test": cmd_test, "python": cmd_python}


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help"):
        print("usage: ./atlas {run,test,bench,analyze,replay,mc,python} ...")
        return 0
    cmd, rest = argv[0], argv[1:]
    if cmd not in COMMANDS:
        print(f"atlas: unknown command {cmd!r} (try ./atlas --help)", file=sys.stderr)
        return 2
    return COMMANDS[cmd](rest) or 0


if __name__ == "__main__":
    raise SystemExit(main())
