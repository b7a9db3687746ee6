"""The command line of the open-loop replay: ``./atlas replay BAG --node NAME [--command CMD]``
(see the package docstring for what a replay does and its exit status)."""

from __future__ import annotations

import argparse
import json
import sys

from atlas_sim.replay import replay
from atlas_sim.replay.compare import Divergence
from atlas_sim.replay.errors import EXIT_DIVERGED, EXIT_NODE_FAILED, EXIT_SAME, EXIT_USAGE, NodeFailed, ReplayError


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="./atlas replay",
        description="Re-run one node open-loop against the inputs recorded in a bag and report the first "
        "divergence of its outputs. Exit 0: none; 1: diverged; 2: usage or bag error; "
        "3: the node failed to run.",
    )
    ap.add_argument("bag", help="the run's bag directory (or the run directory holding bag/)")
    ap.add_argument("--node", required=True, help="module to replay, e.g. gnc")
    ap.add_argument(
        "--command", help="run this command as the node (a candidate), instead of the module class in-process"
    )
    ap.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="change the bag's scenario before the replay (VALUE is YAML), e.g. "
        "modules.gnc.params.command.throttle_max=0.9; repeatable",
    )
    ap.add_argument("--seed", type=int, help="override the seed of the recorded scenario")
    ap.add_argument("--rtol", type=float, default=0.0, help="relative tolerance on float fields (default exact)")
    ap.add_argument("--atol", type=float, default=0.0, help="absolute tolerance on float fields (default exact)")
    ap.add_argument("--ignore-events", action="store_true", help="do not compare the node's /atlas/events")
    ap.add_argument(
        "--keep-going", action="store_true", help="count every diverging message instead of stopping at the first"
    )
    ap.add_argument(
        "--out",
        help="run directory of a --command replay (scenario, logs); default a temporary "
        "one, removed unless the node failed",
    )
    ap.add_argument("--handshake-timeout", type=float, help="seconds (default: the scenario's)")
    ap.add_argument("--watchdog", type=float, help="seconds per step (default: the scenario's watchdog_s)")
    ap.add_argument("--json", help="also write the report as JSON to this file")
    try:
        args = ap.parse_args(argv)
    except SystemExit as exc:
        return EXIT_USAGE if exc.code else EXIT_SAME
    if args.rtol < 0 or args.atol < 0:
        print("atlas replay: --rtol and --atol must not be negative", file=sys.stderr)
        return EXIT_USAGE
    try:
        report = replay(
            args.bag,
            args.node,
            args.command,
            args.set,
            args.seed,
            args.rtol,
            args.atol,
            args.ignore_events,
            args.out,
            args.handshake_timeout,
            args.watchdog,
            args.keep_going,
        )
    except ReplayError as exc:
        print(f"atlas replay: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except NodeFailed as exc:
        print(f"atlas replay: the replayed node failed: {exc}", file=sys.stderr)
        if args.json:
            with open(args.json, "w") as fh:
                json.dump({"node": args.node, "failed": str(exc)}, fh, indent=1)
        return EXIT_NODE_FAILED
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(report, fh, indent=1)
    who = f"{args.node} ({args.command})" if args.command else f"{args.node} (in-process)"
    print(
        f"atlas replay of {report['bag']} ({report['scenario']}, seed {report['seed']}, recorded "
        f"{report['recorded_mode'] or '?'}): {who}"
    )
    if report["diverged"]:  # the divergence once: where, then both values (arrays can be long)
        d = report["divergence"]
        print(f"  {Divergence(d['topic'], d['t_ns'], d['field'], d['recorded'], d['replayed']).where(args.node)}")
        print(f"  recorded {d['recorded']}")
        print(f"  replayed {d['replayed']}")
        if args.keep_going:
            print(f"  {report['divergences']} diverging messages over {report['steps']} steps")
    else:
        print(f"  {report['text']}")
    print(f"  wall {report['wall_s']:.2f} s")
    return EXIT_DIVERGED if report["diverged"] else EXIT_SAME


if __name__ == "__main__":
    raise SystemExit(main())
