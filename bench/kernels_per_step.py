#!/usr/bin/env python3
"""The kernels one time step launches on the GPU, and their GPU time, from two Nsight Compute
runs of the same start that differ only in the number of timed steps (bench_throughput
--warmup 0 --steps A, then --steps B; bench/device/rigid_concurrency_paths.sh writes them as
ncu_BOND_A.csv and ncu_BOND_B.csv): what the longer run launched beyond the shorter one, per step.
Set-up kernels (the first neighbour search, the start's operator) cancel in the difference.

Usage: python3 bench/kernels_per_step.py A.csv B.csv [--steps A B] [--label NAME]
"""

from __future__ import annotations

import argparse
import csv
import io
import re
import sys
from collections import defaultdict
from pathlib import Path

# ncu's duration units, in microseconds.
# ncu 2025 writes ns, us, ms; older versions nsecond, usecond, msecond.
UNITS = {"nsecond": 1e-3, "usecond": 1.0, "msecond": 1e3, "second": 1e6,
         "ns": 1e-3, "us": 1.0, "ms": 1e3, "s": 1e6}


def short_name(kernel: str) -> str:
    """The kernel's own name: no namespaces, template arguments or parameter list."""
    name = kernel.replace("(anonymous namespace)", "anonymous").split("(")[0]
    depth, out = 0, []
    for ch in name:  # drop <...>, nested
        if ch == "<":
            depth += 1
        elif ch == ">":
            depth -= 1
        elif depth == 0:
            out.append(ch)
    name = "".join(out).strip()
    name = re.sub(r"^void\s+", "", name)
    return name.split("::")[-1]


def read_kernels(path: Path) -> dict:
    """{kernel name: (launches, GPU microseconds)} of one ncu --csv run (gpu__time_duration.sum)."""
    text = path.read_text(errors="replace")
    start = text.find('"ID"')
    if start < 0:
        raise ValueError(f"{path}: no ncu CSV table (no \"ID\" header)")
    out = defaultdict(lambda: [0, 0.0])
    for row in csv.DictReader(io.StringIO(text[start:])):
        if row.get("Metric Name") != "gpu__time_duration.sum":
            continue
        unit = UNITS.get(row.get("Metric Unit", ""), None)
        if unit is None:
            raise ValueError(f"{path}: unknown duration unit {row.get('Metric Unit')!r}")
        name = short_name(row["Kernel Name"])
        out[name][0] += 1
        out[name][1] += float(row["Metric Value"].replace(",", "")) * unit
    return {k: (v[0], v[1]) for k, v in out.items()}


def per_step(short: dict, long: dict, steps: int) -> dict:
    """{kernel: (launches per step, GPU µs per step)} of what `long` ran beyond `short`."""
    out = {}
    for name in set(short) | set(long):
        n0, t0 = short.get(name, (0, 0.0))
        n1, t1 = long.get(name, (0, 0.0))
        if n1 != n0 or t1 != t0:
            out[name] = ((n1 - n0) / steps, (t1 - t0) / steps)
    return out


def table(rows: dict, label: str) -> str:
    lines = [f"| kernel ({label}) | launches per step | GPU µs per step |", "|---|---|---|"]
    for name, (n, t) in sorted(rows.items(), key=lambda kv: -kv[1][1]):
        lines.append(f"| `{name}` | {n:g} | {t:.1f} |")
    n = sum(v[0] for v in rows.values())
    t = sum(v[1] for v in rows.values())
    lines.append(f"| **all** | **{n:g}** | **{t:.1f}** |")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("short", type=Path)
    ap.add_argument("long", type=Path)
    ap.add_argument("--steps", type=int, nargs=2, default=(2, 4), metavar=("A", "B"))
    ap.add_argument("--label", default="")
    args = ap.parse_args(argv)
    a, b = args.steps
    if b <= a:
        print(f"--steps {a} {b}: the second run must have more steps", file=sys.stderr)
        return 2
    rows = per_step(read_kernels(args.short), read_kernels(args.long), b - a)
    print(table(rows, args.label or args.long.stem))
    return 0


if __name__ == "__main__":
    sys.exit(main())
