"""The atlas command line: run, test, bench, analyze, replay, mc."""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

DEFAULT_SCENARIO = "scenarios/nominal.yaml"


def _root() -> str:
    return os.environ.get("ATLAS_ROOT", os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def cmd_run(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(prog="./atlas run", description="Run a scenario (distributed by default).")
    ap.add_argument("scenario", nargs="?", default=os.path.join(_root(), DEFAULT_SCENARIO))
    ap.add_argument("--out", help="run directory (default runs/<scenario>-<time>)")
    ap.add_argument("--mode", choices=("distributed", "composed"), default="distributed")
    ap.add_argument("--seed", type=int, help="override the scenario seed")
    ap.add_argument("--gnc-command", help="replace the GNC node's command (a shell-style command line)")
    ap.add_argument("--plan", action="store_true", help="print the schedule and exit; nothing is started")
    ap.add_argument("--quiet", action="store_true", help="no progress line")
    args = ap.parse_args(argv)
    from atlas_core.config import ConfigError
    from atlas_sim.scenario import load
    from atlas_sim.schedule import Plan
    overrides = {}
    if args.gnc_command:
        overrides["gnc"] = {"command": args.gnc_command}
    try:
        scen = load(args.scenario, seed=args.seed, overrides=overrides)
    except ConfigError as exc:
        print(f"atlas: scenario refused: {exc}", file=sys.stderr)
        return 2
    if args.plan:
        print(Plan(scen).describe())
        return 0
    out = args.out or os.path.join(_root(), "runs", f"{scen.name}-{time.strftime('%Y%m%d-%H%M%S')}-{os.getpid()}")
    if os.path.exists(os.path.join(out, "bag")):
        print(f"atlas: {out} already holds a run; choose another --out", file=sys.stderr)
        return 2
    os.makedirs(out, exist_ok=True)
    progress = not args.quiet and (sys.stderr.isatty() or os.environ.get("ATLAS_PROGRESS") == "1")
    print(f"atlas: running {scen.name} ({args.mode}, seed {scen.seed}) -> {out}", file=sys.stderr)
    from atlas_sim.summary import render
    if args.mode == "composed":
        from atlas_sim.composed import run_composed
        summary = run_composed(scen, out, progress=progress)
    else:
        from atlas_sim.distributed import run_distributed
        summary = run_distributed(scen, out, progress=progress)
    print(render(summary))
    return 1 if summary["outcome"] == "aborted" else 0


def cmd_test(argv: list[str]) -> int:
    args = argv or ["tests"]
    return subprocess.call([sys.executable, "-m", "pytest", *args], cwd=_root())


def cmd_python(argv: list[str]) -> int:
    os.execv(sys.executable, [sys.executable, *argv])


def cmd_bench(argv: list[str]) -> int:
    from atlas_sim.bench import main
    return main(argv)


def _lazy(modname: str):
    def run(argv):
        mod = __import__(modname, fromlist=["main"])
        return mod.main(argv)
    return run


COMMANDS = {"run": cmd_run, "test": cmd_test, "python": cmd_python, "bench": cmd_bench,
            "analyze": _lazy("atlas_sim.analyze"), "replay": _lazy("atlas_sim.replay"), "mc": _lazy("atlas_sim.mc")}

USAGE = """usage: ./atlas COMMAND [ARGS]

  run [SCENARIO] [--mode distributed|composed] [--seed N] [--out DIR] [--plan]
  test [PYTEST ARGS]
  bench
  analyze BAG|RUN_DIR [--out DIR] [--no-plots]
  replay BAG --node gnc [--command CMD] [--set KEY=VALUE] [--rtol R] [--json FILE]
                         exit 0: no divergence, 1: diverged, 2: usage or bag error, 3: node failed
  mc CAMPAIGN|SCENARIO [--runs N] [--workers W] [--scheduler ADDRESS] [--out DIR] [--seed S]
                       [--keep-bags 1,5] [--rerun K]
  python [ARGS]          the project's Python with ROS 2 and atlas_msgs on the path
"""


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help", "help"):
        print(USAGE)
        return 0
    cmd, rest = argv[0], argv[1:]
    if cmd not in COMMANDS:
        print(f"atlas: unknown command {cmd!r}\n{USAGE}", file=sys.stderr)
        return 2
    try:
        return COMMANDS[cmd](rest) or 0
    except KeyboardInterrupt:
        print("atlas: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    raise SystemExit(main())
