"""The transition campaign on the distributed engine: the same results as the serial run, resumable."""
from __future__ import annotations

import json
from dataclasses import asdict


def test_campaign_on_two_workers_gives_the_serial_results(mini, tmp_path):
    from thor_transition.campaign import CampaignConfig, run_campaign, run_campaign_distributed

    # short flights (10.5 s: hover, FT-a, FT-b, the start of cruise) keep the test fast
    config = CampaignConfig(reach_cruise_by_s=9.5, settle_s=0.5, window_s=0.5)
    serial = run_campaign(mini, 3, 4, tmp_path / "serial", config, figures=False, only=[0, 2])
    dist = run_campaign_distributed("mini", 3, 4, tmp_path / "dist", config, figures=False, only=[0, 2], workers=2,
                                    progress=False)

    def same(r):
        return {**json.loads(json.dumps(asdict(r))), "wall_s": None}

    assert [r.index for r in dist] == [0, 2]
    assert [same(r) for r in dist] == [same(r) for r in serial]
    assert any(r.t_ft_a_s is not None for r in dist)  # the flights got into the transition
    js = json.loads((tmp_path / "dist" / "campaign.json").read_text())
    assert [c["index"] for c in js["cases"]] == [0, 2] and js["seed"] == 4
    # the whole campaign on the same folder flies only the case not done yet
    again = run_campaign_distributed("mini", 3, 4, tmp_path / "dist", config, figures=False, workers=0, progress=False)
    m = json.loads((tmp_path / "dist" / "manifest.json").read_text())
    assert [r.index for r in again] == [0, 1, 2] and m["runs"][-1]["found_done"] == 2 and m["runs"][-1]["ran"] == 1
