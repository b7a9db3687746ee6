"""The atlas command line: run, test, bench, analyze, replay, mc."""

from __future__ import annotations

import argparse
import os
import subprocess
import sys

DEFAULT_SCENARIO = "scenarios/nominal.yaml"


def _root() -> str:
    return os.environ.get("ATLAS_ROOT", os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


class _OneLineParser(argparse.ArgumentParser):
    """An ArgumentParser whose usage errors are one line (exit 2), like every other refusal."""

    def error(self, message):
        self.exit(2, f"{self.prog}: {message} (see {self.prog} --help)\n")


def cmd_run(argv: list[str]) -> int:
    ap = _OneLineParser(prog="./atlas run", description="Run a scenario (distributed by default).")
    ap.add_argument("scenario", nargs="?", default=os.path.join(_root(), DEFAULT_SCENARIO))
    ap.add_argument(
        "--out", help="run directory (default runs/<scenario>-<time>-<pid>-<n>, under $ATLAS_RUNS_DIR when set)"
    )
    ap.add_argument(
        "--mode",
        choices=("distributed", "composed", "hybrid"),
        default="distributed",
        help="composed with a module command (--gnc-command, modules.X.command) runs hybrid",
    )
    ap.add_argument("--seed", type=int, help="override the scenario seed (0 .. 2**64-1)")
    ap.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="change the scenario at a dotted path before the run (VALUE is YAML), e.g. "
        "modules.gnc.params.command.throttle_max=0.9; repeatable; recorded in the bag",
    )
    ap.add_argument("--gnc-command", help="replace the GNC node's command (a shell-style command line)")
    ap.add_argument("--plan", action="store_true", help="print the schedule and exit; nothing is started")
    ap.add_argument(
        "--params",
        action="store_true",
        help="with --plan: print the parameters of every module as run (params.yaml: defaults "
        "and overrides) instead of the schedule",
    )
    ap.add_argument("--quiet", action="store_true", help="no progress line")
    ap.add_argument("--live", action="store_true", help="stream the run to Foxglove (WebSocket) while it flies")
    ap.add_argument("--port", type=int, default=8765, help="port of the live view (default 8765)")
    ap.add_argument(
        "--realtime",
        nargs="?",
        type=float,
        const=1.0,
        metavar="FACTOR",
        help="pace sim time at FACTOR x wall-clock time (default 1 when given without a value)",
    )
    args = ap.parse_args(argv)
    if args.realtime is not None and not (args.realtime > 0 and args.realtime < 1e6):
        print(f"atlas: --realtime: the factor must be > 0, got {args.realtime:g}", file=sys.stderr)
        return 2
    if not 1 <= args.port <= 65535:
        print(f"atlas: --port: must be 1..65535, got {args.port}", file=sys.stderr)
        return 2
    if args.params and not args.plan:
        print(
            "atlas: --params goes with --plan (./atlas run SCENARIO --plan --params prints the resolved "
            "parameters and starts nothing; a run writes them to RUN_DIR/params.yaml)",
            file=sys.stderr,
        )
        return 2
    from atlas_core.config import ConfigError
    from atlas_core.module import ModuleError
    from atlas_sim.run.rundir import RunDirError, RunDirTaken, describe_os_error, new_run_dir
    from atlas_sim.run.scenario import load
    from atlas_sim.run.schedule import Plan

    overrides = {}
    if args.gnc_command:
        overrides["gnc"] = {"command": args.gnc_command}
    try:
        scen = load(args.scenario, seed=args.seed, overrides=overrides, sets=args.set)
    except ConfigError as exc:
        print(f"atlas: scenario refused: {exc}", file=sys.stderr)
        return 2
    if args.plan and args.params:
        from atlas_sim.run.scenario import params_yaml

        sys.stdout.write(params_yaml(scen))
        return 0
    if args.plan:
        from atlas_sim.ros.lockstep import describe_interface

        print(Plan(scen).describe())
        print(describe_interface(scen))
        return 0
    commanded = [m.name for m in scen.modules if m.command]
    if args.mode == "hybrid" and not commanded:
        print("atlas: --mode hybrid needs a module command (--gnc-command or modules.<name>.command)", file=sys.stderr)
        return 2
    if args.mode == "composed" and commanded:
        print(
            f"atlas: {', '.join(commanded)} given as a command: running hybrid (the built-in modules composed, "
            f"{', '.join(commanded)} as a ROS 2 node)",
            file=sys.stderr,
        )
        args.mode = "hybrid"
    try:
        out = new_run_dir(args.out, scen.name, args.mode)
    except RunDirTaken as exc:
        print(f"atlas: {exc}; choose another --out", file=sys.stderr)
        return 2
    except RunDirError as exc:
        print(f"atlas: cannot run: {exc}", file=sys.stderr)
        return 2
    progress = not args.quiet and (sys.stderr.isatty() or os.environ.get("ATLAS_PROGRESS") == "1")
    print(f"atlas: running {scen.name} ({args.mode}, seed {scen.seed}) -> {out}", file=sys.stderr)
    from atlas_sim.run.summary import render
    from atlas_sim.api import execute

    try:
        summary = execute(
            scen, out, args.mode, progress=progress, live_port=args.port if args.live else None, realtime=args.realtime
        )
    except OSError as exc:  # the output directory failed under the run (full, unmounted, ...)
        print(f"atlas: run failed: {describe_os_error(exc, out)}", file=sys.stderr)
        return 1
    except ModuleError as exc:  # a module could not be built from valid params (names the module)
        print(f"atlas: run failed: {' '.join(str(exc).split())}", file=sys.stderr)
        return 1
    print(render(summary))
    return 1 if summary["outcome"] == "aborted" else 0


def test_args(argv: list[str]) -> list[str]:
    """pytest's arguments for ``./atlas test ARGS``: the tests spread over ATLAS_TEST_JOBS pytest-xdist
    workers (default 2, the cores of the reference machine; 1 runs them in this process), a test
    file to one worker (``--dist loadfile``: a module's fixtures, a run or a build shared by its
    tests, are made once, not once per worker), unless ARGS choose themselves (-n N, -p no:xdist,
    --dist)."""
    jobs = os.environ.get("ATLAS_TEST_JOBS", "2")
    chosen = "no:xdist" in argv or any(
        a == "--numprocesses" or (a.startswith("-n") and not a.startswith("--")) or a.startswith("--numprocesses=")
        for a in argv
    )
    if chosen or jobs == "1":
        return list(argv)
    dist = [] if any(a == "--dist" or a.startswith("--dist=") for a in argv) else ["--dist", "loadfile"]
    return ["-n", jobs, *dist, *argv]


def cmd_test(argv: list[str]) -> int:
    return subprocess.call([sys.executable, "-m", "pytest", *test_args(argv)], cwd=_root())


def cmd_python(argv: list[str]) -> int:
    os.execv(sys.executable, [sys.executable, *argv])


def _build_env() -> dict:
    """The CMake cache entries of an example node in C: the venv, atlas_msgs, libpython, the wheels' .libs."""
    import glob
    import sysconfig

    venv = sys.prefix
    msgs = next(
        (
            p
            for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep)
            if os.path.isdir(os.path.join(p, "include", "atlas_msgs"))
        ),
        os.path.join(_root(), "ros_ws", "install", "atlas_msgs"),
    )
    site = sysconfig.get_paths()["purelib"]
    libs = sorted(glob.glob(os.path.join(site, "ros_*.libs")))
    return {
        "ATLAS_VENV": venv,
        "ATLAS_MSGS_PREFIX": msgs,
        "ATLAS_PYTHON_LIBDIR": sysconfig.get_config_var("LIBDIR"),
        "ATLAS_WHEEL_LIBS": ";".join(libs),
    }


def cmd_build_example(argv: list[str]) -> int:
    import shutil

    ap = argparse.ArgumentParser(
        prog="./atlas build-example",
        description="Build an example node in C (examples/NAME/CMakeLists.txt) with CMake.",
    )
    ap.add_argument("name", help="the folder under examples/, e.g. c_candidate_gnc")
    ap.add_argument(
        "-D",
        dest="defines",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="a CMake cache entry, e.g. -DMISBEHAVE=extra",
    )
    ap.add_argument("--build-dir", help="build folder (default examples/NAME/build)")
    args = ap.parse_args(argv)
    src = os.path.join(_root(), "examples", args.name)
    if not os.path.isfile(os.path.join(src, "CMakeLists.txt")):
        print(f"atlas: build-example: no examples/{args.name}/CMakeLists.txt", file=sys.stderr)
        return 2
    for tool, hint in (
        ("cmake", "install cmake (apt-get install cmake)"),
        ("cc", "install a C compiler (apt-get install build-essential)"),
    ):
        if not shutil.which(tool) and not (tool == "cc" and shutil.which("gcc")):
            print(
                f"atlas: build-example: no {'C compiler (cc)' if tool == 'cc' else tool} on PATH: {hint}",
                file=sys.stderr,
            )
            return 2
    build = os.path.abspath(args.build_dir or os.path.join(src, "build"))
    os.makedirs(build, exist_ok=True)
    log_path = os.path.join(build, "build.log")
    cache = {**_build_env(), **dict(d.split("=", 1) for d in args.defines if "=" in d)}
    configure = ["cmake", "-S", src, "-B", build, *(f"-D{k}={v}" for k, v in cache.items())]
    with open(log_path, "w") as log:
        for cmd in (configure, ["cmake", "--build", build, "--parallel", "2"]):
            log.write("$ " + " ".join(cmd) + "\n")
            log.flush()
            r = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
            log.write(r.stdout)
            if r.returncode != 0:
                named = [ln.strip() for ln in r.stdout.splitlines() if "atlas-build:" in ln]
                errors = [ln.strip() for ln in r.stdout.splitlines() if " error: " in ln or "CMake Error" in ln]
                why = (
                    named[0].split("atlas-build:", 1)[1].strip()
                    if named
                    else errors[0]
                    if errors
                    else f"{cmd[0]} failed"
                )
                print(f"atlas: build-example {args.name}: {why} (full log: {log_path})", file=sys.stderr)
                return 2
    exe = os.path.join(build, args.name)
    print(exe if os.path.exists(exe) else build)
    return 0


def cmd_bench(argv: list[str]) -> int:
    from atlas_sim.bench.cli import main

    return main(argv)


def _lazy(modname: str):
    def run(argv):
        mod = __import__(modname, fromlist=["main"])
        return mod.main(argv)

    return run


COMMANDS = {
    "run": cmd_run,
    "test": cmd_test,
    "python": cmd_python,
    "bench": cmd_bench,
    "build-example": cmd_build_example,
    "bag": _lazy("atlas_sim.bag.bagtool"),
    "analyze": _lazy("atlas_sim.analysis.cli"),
    "replay": _lazy("atlas_sim.replay.cli"),
    "mc": _lazy("atlas_sim.montecarlo.cli"),
    "linearize": _lazy("atlas_sim.linear.linearize"),
    "tune": _lazy("atlas_sim.linear.tune"),
}

USAGE = """usage: ./atlas COMMAND [ARGS]

  run [SCENARIO] [--mode distributed|composed|hybrid] [--seed N] [--out DIR] [--set KEY=VALUE] [--plan [--params]]
  test [PYTEST ARGS]
  bench
  analyze BAG|RUN_DIR [--out DIR] [--no-plots]
  replay BAG --node gnc [--command CMD] [--set KEY=VALUE] [--rtol R] [--json FILE]
                         exit 0: no divergence, 1: diverged, 2: usage or bag error, 3: node failed
  mc CAMPAIGN|SCENARIO [--runs N | --verify] [--max-runs N] [--max-wall S] [--workers W]
                       [--scheduler ADDRESS] [--out DIR] [--seed S] [--set KEY=VALUE]
                       [--keep-bags 1,5] [--rerun K]
                       --verify exit 0: all met, 1: violated, 3: undecided; 130: interrupted
  linearize [SCENARIO] [--at PHASE|TIME_S ...] [--out DIR] [--set KEY=VALUE]
                         stability margins of every loop; exit 1 when a requirement fails
  tune SCENARIO --loop NAME --param PATH --values a,b,c [--runs N] [--campaign FILE]
                         margins and a short Monte Carlo per candidate value
  build-example NAME [-DKEY=VALUE] [--build-dir DIR]
                         build examples/NAME (a node in C, CMake) into examples/NAME/build/NAME
  bag repair BAG         rewrite the indexes of a bag left by a killed recorder (readable up to its last chunk)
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
