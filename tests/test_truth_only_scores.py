"""Ground truth only scores: production code (training, the services, the robot, the demo,
the commands) reads the sensor network's own samples, never ``truth/*``, and no default
picks the simulator's ground truth. Scoring code (metrics, the evaluation's truth readers)
and the simulator, which publishes it, are the only places ``truth/`` may appear; an
explicit ``--tracks truth`` stays possible for ablations, but never as a default."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PRODUCTION = [ROOT / "src" / "netrobot", ROOT / "services"]
SIMULATOR = ROOT / "src" / "netrobot" / "sim"
"""Publishes ground truth; never imported by production code (tests/test_layering.py)."""

SCORING = {
    "src/netrobot/keys.py": "the key table declares the truth kinds",
    "src/netrobot/messages.py": "declares the truth sample types",
    "src/netrobot/learning/evaluation.py": "read_truth_events: scores stop names",
    "src/netrobot/perception/metrics.py": "tracking metrics against ground truth",
    "src/netrobot/view/bridge.py": "shows ground truth beside the tracks, on its own topic",
    "src/netrobot/deploy/manifest.py": "declares what the simulator publishes",
    "src/netrobot/cli/perception.py": "export-atc --truth: an explicit export, off by default",
    "src/netrobot/cli/sim.py": "netrobot simulate says what the simulator publishes",
}
"""Files that may name ``truth/`` keys, and why."""

TRUTH_KEY = re.compile(r"""truth/|["']truth["']\s*,\s*["'](track|formation|utterance|event)""")
TRUTH_DEFAULTS = [
    re.compile(r"use_truth\w*\s*(:\s*bool\s*)?=\s*True"),
    re.compile(r"""["']--tracks["']\s*,\s*["']truth["']"""),
    re.compile(r"""track_kind\s*(:\s*str\s*)?=\s*["']truth["']"""),
    re.compile(r"""default\s*=\s*["']truth["']"""),
    re.compile(r"""tracks?\s*(:\s*str\s*)?=\s*["']truth["']"""),
]


def _production_files() -> list[Path]:
    files = [f for root in PRODUCTION for f in sorted(root.rglob("*.py"))]
    return [f for f in files if SIMULATOR not in f.parents]


def _hits(patterns: list[re.Pattern[str]], allowed: set[str]) -> list[str]:
    out = []
    for f in _production_files():
        rel = f.relative_to(ROOT).as_posix()
        if rel in allowed:
            continue
        for n, line in enumerate(f.read_text().splitlines(), 1):
            if any(p.search(line) for p in patterns):
                out.append(f"{rel}:{n}: {line.strip()}")
    return out


def test_the_guard_reads_the_production_tree():
    names = {f.relative_to(ROOT).as_posix() for f in _production_files()}
    assert "src/netrobot/learning/episodes.py" in names
    assert "src/netrobot/cli/demo.py" in names
    assert not any(n.startswith("src/netrobot/sim/") for n in names)
    assert set(SCORING) <= names, set(SCORING) - names


def test_only_scoring_code_names_truth_keys():
    assert _hits([TRUTH_KEY], set(SCORING)) == []


def test_no_default_picks_ground_truth():
    assert _hits(TRUTH_DEFAULTS, set()) == []


def test_the_guard_catches_what_it_is_for():
    bad = ['def read(paths, *, use_truth_tracks: bool = True):',
           'procs.start("x", ["segments", "--tracks", "truth"])',
           'def loop(track_kind: str = "truth"):',
           'topics = [f"{ROOT}/*/truth/track/*"]',
           'keys.key("truth", "track", 1)']
    for line in bad:
        assert any(p.search(line) for p in [TRUTH_KEY, *TRUTH_DEFAULTS]), line
    assert not any(p.search('track_kind: str = "perception"') for p in TRUTH_DEFAULTS)
