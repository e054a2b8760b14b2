"""scripts/njmax_ab.sh benches the leap course as it is (njmax 204) and a copy with njmax 160, alternately."""

import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_both_variants_are_benched_and_compared(tmp_path):
    env = {**os.environ, "PYTHON": sys.executable, "DEVICE": "cpu"}
    done = subprocess.run(["bash", "scripts/njmax_ab.sh", str(tmp_path), "2", "2", "1"], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    rows = {p.name: json.loads(p.read_text())[0] for p in tmp_path.glob("njmax-*.json")}
    assert sorted(rows) == ["njmax-160-1.json", "njmax-204-1.json"]
    assert rows["njmax-160-1.json"]["njmax"] == 160 and rows["njmax-204-1.json"]["njmax"] == 204
    course = (ROOT / "courses" / "leap.toml").read_text().splitlines()
    copy = (tmp_path / "leap-njmax160.toml").read_text().splitlines()
    changed = [a for a, b in zip(course, copy, strict=True) if a != b]
    assert changed == [line for line in course if line.startswith("njmax")]
    assert "204 / 160 = " in done.stdout.splitlines()[-1]
