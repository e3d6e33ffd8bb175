"""Every command that takes a file or a directory, given a bad one: a missing path, a
directory, a text file, a truncated MCAP file for what it reads; an unwritable place or an
existing file for what it writes. Each exits non-zero with one line on stderr naming the
path, never a traceback, and does not start its work (no bus session: commands that open
one get an isolated loopback listener).

"Unwritable" is a read-only file system mounted over an empty directory in the command's own
mount namespace when the tests run as root (root writes anywhere else), else a 0555
directory."""

from __future__ import annotations

import os
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

pytestmark = pytest.mark.timeout(1200)
"""The module's cases are ~130 fresh interpreters, run once for all tests in its first
test's setup: minutes on a loaded 2-core machine."""

NETROBOT = [sys.executable, "-m", "netrobot"]
ISOLATED = ["-l", "tcp/127.0.0.1:0"]
IN, OUT = "{in}", "{out}"

TOPOLOGY = """site: s
router: box
hosts:
  box:
    address: 127.0.0.1
    services:
      - {name: router, command: router}
"""

# (name, argv, the good input where the row tests an output, the good output where it tests
# an input); an input row's cases depend on whether the command reads a file or a directory.
ROWS: list[tuple[str, list[str], str, str]] = [
    ("play", ["play", IN, *ISOLATED], "recording", ""),
    ("info", ["info", IN], "recording", ""),
    ("info --json", ["info", "--json", IN], "recording", ""),
    ("cat", ["cat", IN], "recording", ""),
    ("recover", ["recover", IN, "-o", OUT], "truncated", "new.mcap"),
    ("merge", ["merge", IN, "-o", OUT], "recording", "new.mcap"),
    ("export-atc", ["export-atc", IN, "-o", OUT], "recording", "new.csv"),
    ("perceive", ["perceive", IN, "-o", OUT], "recording", "new.mcap"),
    ("train", ["train", IN, "-o", OUT, "--no-progress"], "recording", "new-model"),
    ("evaluate", ["evaluate", IN, "-o", OUT, "--no-progress"], "recording", "new-report"),
    ("predict --input", ["predict", "--model", "{model}", "--input", IN, "-o", OUT],
     "recording", "new.jsonl"),
    ("predict --model", ["predict", "--model", IN, "--input", "{recording}"], "", ""),
    ("segments", ["segments", "--model", IN, *ISOLATED], "", ""),
    ("formations", ["formations", "--model", IN, *ISOLATED], "", ""),
    ("clusters", ["clusters", "--model", IN, *ISOLATED], "", ""),
    ("behave", ["behave", "--model", IN, *ISOLATED], "", ""),
    ("gestures", ["gestures", "--model", IN, *ISOLATED], "", ""),
    ("teach", ["teach", IN, "--evaluate"], "", ""),
    ("teach -o", ["teach", "{recording}", "-o", OUT], "", ""),
    ("announce", ["announce", IN, *ISOLATED], "", ""),
    ("view", ["view", "--model", IN, "--port", "0", *ISOLATED], "", ""),
    ("record", ["record", "-o", OUT, "--duration", "0.1", *ISOLATED], "", ""),
    ("simulate -o", ["simulate", "-n", "1", "-o", OUT], "", ""),
    ("simulate --plot", ["simulate", "-n", "1", "-o", "{fresh}", "--plot", OUT], "", ""),
    ("simulate --scenario", ["simulate", "-n", "1", "--scenario", IN, "-o", "{fresh}"], "",
     ""),
    ("demo -o", ["demo", "--quick", "-o", OUT], "", ""),
    ("demo --plot", ["demo", "--quick", "-o", "{fresh}", "--plot", OUT], "", ""),
    ("robot --wav-dir", ["robot", "--no-espeak", "--wav-dir", OUT, *ISOLATED], "", ""),
    ("phones --tls-cert", ["phones", "--port", "0", "--tls-cert", IN, "--tls-key",
                           "{text}", *ISOLATED], "", ""),
    ("topics -c", ["topics", "-c", IN, "--duration", "0.1"], "", ""),
    ("deploy certs", ["deploy", "certs", IN, "-o", OUT], "topology", "new-certs"),
    ("deploy secrets", ["deploy", "secrets", IN, "-o", OUT], "topology", "new-secrets"),
    ("deploy render", ["deploy", "render", IN, "-o", OUT], "topology", "new-render"),
    ("up", ["up", IN, "--host", "box", "--state-dir", OUT], "topology", "new-state"),
    ("up --config-dir", ["up", "{topology}", "--host", "box", "--config-dir", IN], "", ""),
]
DIRECTORY_INPUTS = {"predict --model", "segments", "formations", "clusters", "behave", "gestures",
                    "announce", "view", "up --config-dir"}
INPUT_CASES = ("missing", "directory", "text", "truncated")
OUTPUT_CASES = ("unwritable", "existing")


def _cases():
    for name, argv, good_input, good_output in ROWS:
        if IN in argv:
            for case in INPUT_CASES:
                if (name, case) == ("recover", "truncated"):
                    continue  # what recover is for (tests/test_cli.py)
                yield pytest.param(name, argv, case, "", good_output, id=f"{name}-{case}")
        if OUT in argv:
            for case in OUTPUT_CASES:
                yield pytest.param(name, argv, case, good_input, "", id=f"{name}-{case}")


@pytest.fixture(scope="module")
def files(tmp_path_factory) -> dict[str, Path]:
    """Good and bad files: a simulated recording, a model trained on it, a topology ..."""
    from netrobot.demo.perceived import simulate_perceived
    from netrobot.sim.scenario import load_scenario

    tmp = tmp_path_factory.mktemp("files")
    recording = tmp / "sim.mcap"
    simulate_perceived(load_scenario("camera-shop"), recording, interactions=2, seed=5)
    model = tmp / "model"
    subprocess.run([*NETROBOT, "train", str(recording), "-o", str(model), "--predictor",
                    "majority", "--no-progress"], check=True, capture_output=True, timeout=300)
    truncated = tmp / "truncated.mcap"
    truncated.write_bytes(recording.read_bytes()[: recording.stat().st_size // 2])
    text = tmp / "notes.txt"
    text.write_text("not what you think\n" * 20)
    empty_dir = tmp / "empty-dir"
    empty_dir.mkdir()
    topology = tmp / "site.yaml"
    topology.write_text(TOPOLOGY)
    readonly = tmp / "readonly"
    readonly.mkdir()
    return {"recording": recording, "model": model, "truncated": truncated, "text": text,
            "directory": empty_dir, "topology": topology, "readonly": readonly,
            "missing": tmp / "missing.mcap"}


def _unwritable_wrapper(readonly: Path) -> list[str]:
    if os.geteuid() != 0:
        readonly.chmod(0o555)
        return []
    mount = 'mount -t tmpfs -o ro,size=4k netrobot-ro "$0" && exec "$@"'
    return ["unshare", "--mount", "sh", "-c", mount, str(readonly)]


def _run_case(files: dict[str, Path], tmp: Path, name: str, template: list[str], case: str,
              good_input: str, good_output: str) -> tuple[Path, subprocess.CompletedProcess]:
    wrapper: list[str] = []
    if case in INPUT_CASES:
        bad = files[case]
        if case == "directory" and name in DIRECTORY_INPUTS:
            bad = files["text"]  # a file where a directory goes
        elif case == "text" and name in DIRECTORY_INPUTS:
            bad = files["directory"]  # a directory that is not what it should be
        values = {IN: bad, OUT: tmp / good_output}
    elif case == "unwritable":
        bad = files["readonly"] / "out"
        values = {IN: files.get(good_input, ""), OUT: bad}
        wrapper = _unwritable_wrapper(files["readonly"])
    else:  # an existing file where the output goes
        bad = tmp / "existing.out"
        bad.write_text("keep me\n")
        values = {IN: files.get(good_input, ""), OUT: bad}
    values |= {"{model}": files["model"], "{recording}": files["recording"],
               "{topology}": files["topology"], "{text}": files["text"],
               "{fresh}": tmp / "fresh.mcap"}
    argv = [str(values.get(a, a)) for a in template]
    env = {**os.environ, "NETROBOT_CACHE": str(tmp / "cache")}
    proc = subprocess.run([*wrapper, *NETROBOT, *argv], capture_output=True, text=True,
                          timeout=180, env=env, cwd=tmp)
    return bad, proc


@pytest.fixture(scope="module")
def outcomes(files, tmp_path_factory) -> dict[str, tuple[Path, subprocess.CompletedProcess]]:
    """Every case run once, three at a time (each is a fresh interpreter)."""
    cases = [p.values for p in _cases()]
    with ThreadPoolExecutor(3) as pool:
        futures = {f"{name}-{case}": pool.submit(
            _run_case, files, tmp_path_factory.mktemp("case"), name, template, case,
            good_input, good_output)
            for name, template, case, good_input, good_output in cases}
    return {key: future.result() for key, future in futures.items()}


@pytest.mark.parametrize(("name", "template", "case", "good_input", "good_output"), list(_cases()))
def test_a_bad_path_is_one_line_naming_it(outcomes, name, template, case, good_input,
                                          good_output):
    bad, proc = outcomes[f"{name}-{case}"]
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert proc.returncode != 0, (proc.args, proc.stdout, proc.stderr)
    assert "Traceback" not in proc.stderr, proc.stderr
    assert len(lines) == 1, proc.stderr
    assert str(bad) in lines[0], lines[0]
    if case == "existing":
        assert bad.read_text() == "keep me\n"
    if case in INPUT_CASES:
        recovering = "netrobot recover" in lines[0]
        assert recovering == (case == "truncated" and "MCAP" in lines[0]), lines[0]
