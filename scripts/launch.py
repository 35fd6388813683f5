#!/usr/bin/env python3
"""Run the ctr node graph on a scenario (the same as ``ctr launch``; see --help).

    scripts/launch.py SCENARIO [--record DIR] [--duration S] [--realtime|--lockstep] [--json]
                      [--domain-id N] [--respawn]

Runs with the project's venv (set up on first use), whatever python started it.
"""
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
VENV = ROOT / ".venv"

if Path(sys.prefix).resolve() != VENV.resolve():
    if not (VENV / "bin" / "python").exists():
        subprocess.run([str(ROOT / "scripts" / "setup")], check=True)
    python = str(VENV / "bin" / "python")
    os.execv(python, [python, str(Path(__file__).resolve()), *sys.argv[1:]])

from ctr_tools.launch_cli import main  # noqa: E402

sys.exit(main())
