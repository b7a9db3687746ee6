"""./atlas bag: bag maintenance.

    ./atlas bag repair BAG     # make a bag left by a killed or failed recorder whole again

``repair`` reads the bag's MCAP file record by record up to the last whole chunk, writes it
again with its indexes and summary, and writes metadata.yaml with the true message counts
(atlas_sim.bag.bagwriter.repair). It prints what was recovered. Exit status 0: repaired (or
already whole), 2: not a bag or unreadable.
"""

from __future__ import annotations

import argparse
import os
import sys


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="./atlas bag")
    sub = ap.add_subparsers(dest="cmd", required=True)
    rp = sub.add_parser("repair", help="rewrite the indexes and summary of a bag from its complete chunks")
    rp.add_argument("bag", help="the bag directory (RUN_DIR/bag) or a run directory")
    args = ap.parse_args(argv)
    from atlas_sim.bag.bagwriter import repair

    bag = args.bag
    if os.path.isdir(os.path.join(bag, "bag")):
        bag = os.path.join(bag, "bag")
    try:
        info = repair(bag)
    except (OSError, ValueError) as exc:
        print(f"atlas bag repair: {bag}: {exc}", file=sys.stderr)
        return 2
    t = "-" if info["t_last_s"] is None else f"{info['t_last_s']:.3f} s"
    state = "was complete" if info["was_complete"] else "was not closed"
    print(
        f"atlas bag repair: {bag}: {info['messages']} messages on {sum(1 for n in info['per_topic'].values() if n)} "
        f"topics up to t = {t} ({state}); indexes and metadata.yaml rewritten"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
