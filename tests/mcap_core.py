"""Run the TypeScript reader @mcap/core (tests/js/check_mcap.mjs) on files from this test run."""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

import pytest

JS_DIR = Path(__file__).parent / "js"


def check_with_mcap_core(*paths: Path, stream: bool = False) -> list[dict]:
    node = shutil.which("node")
    if node is None or not (JS_DIR / "node_modules" / "@mcap" / "core").is_dir():
        pytest.skip("Node.js or tests/js/node_modules missing (make test installs them with npm)")
    args = [
        node,
        str(JS_DIR / "check_mcap.mjs"),
        *(["--stream"] if stream else []),
        *map(str, paths),
    ]
    proc = subprocess.run(args, capture_output=True, text=True, timeout=120)
    return [json.loads(line) for line in proc.stdout.splitlines() if line.strip()]
