"""Builds a bench binary of ``encircle-core`` and returns its path (for the benchmark scripts)."""

from __future__ import annotations

import json
import shlex
import subprocess
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def build_bench(name: str) -> Path:
    """Builds the bench target ``name`` (``cargo bench --no-run``) and returns its executable."""
    cmd = ["cargo", "bench", "--locked", "-p", "encircle-core", "--bench", name, "--no-run"]
    print("$", shlex.join(cmd), flush=True)
    start = time.perf_counter()
    proc = subprocess.run([*cmd, "--message-format=json"], cwd=ROOT, capture_output=True, text=True)
    if proc.returncode != 0:
        print(proc.stderr[-3000:])
        raise RuntimeError(f"{shlex.join(cmd)} failed with status {proc.returncode}")
    for line in proc.stdout.splitlines():
        msg = json.loads(line)
        if msg.get("reason") == "compiler-artifact" and msg["target"]["name"] == name:
            exe = msg.get("executable")
            if exe:
                print(f"(built in {time.perf_counter() - start:.0f} s: {exe})", flush=True)
                return Path(exe)
    raise RuntimeError(f"cargo built no `{name}` bench executable")
