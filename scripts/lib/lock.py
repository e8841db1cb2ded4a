"""Regenerate requirements.lock from requirements.in: exact pins of the whole resolved set.

pip's own ``freeze`` cannot be used: the ROS wheels carry egg-info names (``action_msgs``) that
differ from their PyPI project names (``ros-action-msgs``). The names are therefore taken from the
wheel file names in pip's installation report.
"""

from __future__ import annotations

import json
import re
import subprocess
import sys
import tempfile
from pathlib import Path


def main(repo: Path) -> int:
    with tempfile.TemporaryDirectory() as tmp:
        report = Path(tmp, "report.json")
        subprocess.run(
            [
                sys.executable,
                "-m",
                "pip",
                "install",
                "--dry-run",
                "--ignore-installed",
                "--quiet",
                "--report",
                str(report),
                "-r",
                str(repo / "requirements.in"),
            ],
            check=True,
        )
        data = json.loads(report.read_text())
    pins = set()
    for item in data["install"]:
        filename = item["download_info"]["url"].rsplit("/", 1)[-1]
        name = (
            filename.split("-")[0]
            if filename.endswith(".whl")
            else re.sub(r"-[0-9].*$", "", filename.removesuffix(".tar.gz"))
        )
        name = re.sub(r"[-_.]+", "-", name).lower()
        pins.add(f"{name}=={item['metadata']['version']}")
    header = (
        "# Exact pins of everything in the venv, generated from requirements.in by scripts/lock\n"
    )
    (repo / "requirements.lock").write_text(header + "\n".join(sorted(pins)) + "\n")
    print(f"pinned {len(pins)} packages", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main(Path(sys.argv[1])))
