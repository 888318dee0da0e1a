"""bench/compass_filter.py: the samples it records are the whole input of a USV's filter (replayed, the env's own
filter gives its estimates bit for bit), and its errors are the filters' against the true temperature."""
from __future__ import annotations

import json
import subprocess
import sys

from conftest import ROOT


def test_the_recording_replays_the_envs_filter_exactly_and_scores_every_candidate(tmp_path):
    out = tmp_path / "compass_filter.json"
    subprocess.run([sys.executable, str(ROOT / "bench" / "compass_filter.py"), "--episodes", "1", "--out", str(out)],
                   check=True, capture_output=True, cwd=ROOT)
    result = json.loads(out.read_text())
    for scenario in ("isotherm-eddy", "isotherm-eddy-random"):
        row = result["scenarios"][scenario]
        assert row["replay_exact"] is True
        filters = row["filters"]
        assert set(filters) == {"alpha-beta tau 60 s", "alpha-beta tau 120 s", "compass ekf_q 0.1",
                                "compass ekf_q 0.2", "compass ekf_q 0.3", "compass ekf_q 0.5"}
        # one sample is about 2 km of cross-track: every filter averages it down to a few hundred metres or less
        assert all(10.0 < f["rms_m"] < 500.0 for f in filters.values())
