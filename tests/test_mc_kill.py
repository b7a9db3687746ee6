"""Monte Carlo: a worker process that dies has its run retried; a run that kills every
worker it lands on ends in the table as lost, with the reason."""

from __future__ import annotations

import os

import yaml

from atlas_sim.montecarlo import campaign as C
from tests.helpers import FALLING
from tests.toy_modules import ToyDke


class KillingDke(ToyDke):
    """ToyDke that ends its process (as a crash would) when it is built: once (marker file
    absent), or always."""

    def __init__(self, params, ctx):
        marker = params.get("kill_marker")
        if marker and params.get("kill_always"):
            with open(marker, "a") as fh:
                fh.write(f"{os.getpid()}\n")
            os._exit(17)
        if marker:
            # once: the first builder creates the marker (atomically: two workers may build at
            # the same moment) and dies; every later one builds
            try:
                fd = os.open(marker, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
            except FileExistsError:
                pass
            else:
                os.write(fd, f"{os.getpid()}\n".encode())
                os.close(fd)
                os._exit(17)
        super().__init__(params, ctx)


def _scenario(tmp_path, always: bool) -> str:
    with open(FALLING) as fh:
        raw = yaml.safe_load(fh)
    raw["modules"]["dke"]["class"] = "tests.test_mc_kill:KillingDke"
    raw["modules"]["dke"]["params"].update(kill_marker=str(tmp_path / "killed"), kill_always=always)
    p = tmp_path / "killing.yaml"
    p.write_text(yaml.safe_dump(raw))
    return str(p)


def test_killed_worker_run_is_retried(tmp_path):
    from atlas_sim.montecarlo.engine import run_campaign

    camp = C.load_campaign(_scenario(tmp_path, always=False))
    s = run_campaign(camp, 3, str(tmp_path / "mc"), workers=2, progress=False)
    killed = (tmp_path / "killed").read_text().split()
    assert len(killed) == 1  # one worker died ...
    assert s["runs"] == 3 and s["successes"] == 3  # ... and its run was retried and landed


def test_run_that_always_kills_its_worker_is_reported(tmp_path):
    from atlas_sim.montecarlo.engine import run_campaign
    import pandas as pd

    camp = C.load_campaign(_scenario(tmp_path, always=True))
    out = str(tmp_path / "mc")
    s = run_campaign(camp, 1, out, workers=2, progress=False)
    df = pd.read_csv(os.path.join(out, "campaign.csv"), keep_default_na=False)
    assert s["successes"] == 0 and df["status"][0] == "lost"
    assert "worker lost" in df["failure_reason"][0]
    assert len((tmp_path / "killed").read_text().split()) >= 2  # it was retried before giving up
