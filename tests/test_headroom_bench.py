"""bench/mission2_headroom.py: the bound of any controller whose USVs keep to bands round their isotherms is a
lower bound of the planner's energy, below the bound of the planner's own tracks where they kept to the band,
and lower for a wider band."""
from __future__ import annotations

import json
import subprocess
import sys

from conftest import ROOT


def test_the_any_controller_bound_lies_below_the_planners_track_bound_and_falls_with_the_band(tmp_path):
    out = tmp_path / "headroom.json"
    subprocess.run([sys.executable, str(ROOT / "bench" / "mission2_headroom.py"), "--episodes", "1", "--family",
                    "rendezvous-eddy", "--width", "250", "--width", "2000", "--strip", "9000", "--out", str(out),
                    "-q"], check=True, capture_output=True, cwd=ROOT)
    result = json.loads(out.read_text())
    episode = result["families"]["rendezvous-eddy"]["episodes"][0]
    narrow, wide = (episode["band"][w]["bound_wh"] for w in ("250", "2000"))
    assert episode["success"] and 40.0 < wide < narrow <= episode["track_bound_wh"] < episode["energy_wh"]
    assert 0 < episode["band"]["250"]["isotherm_motion_m"] < 200  # the drifting, wiggling eddy's isotherms moved
    summary = result["families"]["rendezvous-eddy"]["summary"]["widths"]["250"]
    assert summary["seeds_band_bound_above_track_bound"] == 0
    assert summary["band_bound_over_planner"] == narrow / episode["energy_wh"]
