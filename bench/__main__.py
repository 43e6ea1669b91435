"""``python -m bench [--quick] [--only NAME ...]``: run the speed measurements, print them and
merge them into results/bench.json.

Each entry of :data:`MEASUREMENTS` is ``name -> (measure(quick) -> dict, format(dict) -> str)``;
add a measurement by adding an entry.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from collections.abc import Callable
from pathlib import Path

# One BLAS thread, as in the CLI: the targets are per core.
for _var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

from .envs_speed import format_envs, measure_envs  # noqa: E402

Measure = Callable[[bool], dict]
Format = Callable[[dict], str]

MEASUREMENTS: dict[str, tuple[Measure, Format]] = {
    "envs": (measure_envs, format_envs),
}

RESULTS = Path("results") / "bench.json"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m bench", description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="smaller runs, fewer repeats")
    p.add_argument("--only", nargs="+", choices=list(MEASUREMENTS), help="run only these")
    p.add_argument("--out", type=Path, default=RESULTS, help="JSON file to merge results into")
    a = p.parse_args(argv)
    names = a.only or list(MEASUREMENTS)
    data: dict = {}
    if a.out.exists():
        try:
            data = json.loads(a.out.read_text())
        except (OSError, ValueError):
            data = {}
    for name in names:
        measure, fmt = MEASUREMENTS[name]
        res = measure(a.quick)
        res["quick"] = a.quick
        res["measured_at"] = time.strftime("%Y-%m-%dT%H:%M:%S")
        res["machine"] = f"{platform.machine()} {platform.python_version()} cpus={os.cpu_count()}"
        print(f"== {name} ==")
        print(fmt(res))
        data[name] = res
    a.out.parent.mkdir(parents=True, exist_ok=True)
    a.out.write_text(json.dumps(data, indent=2, sort_keys=True) + "\n")
    print(f"wrote {a.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
