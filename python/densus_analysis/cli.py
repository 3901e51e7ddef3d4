"""Command line: summarize runs into a CSV, plot a run's series, plot flow curves.

    python3 -m densus_analysis summarize RUN_DIR [RUN_DIR ...] [--transient 5] [--csv out.csv]
    python3 -m densus_analysis plot-series RUN_DIR --out series.png [--transient 5]
    python3 -m densus_analysis plot-flow-curve runs.csv --out flow.png
"""

from __future__ import annotations

import argparse
import csv
import io
import sys
from pathlib import Path

import numpy as np

from .reader import Run, load_run
from .statistics import DEFAULT_TRANSIENT, describe, steady_mask

STATE_COLUMNS = (
    "particles.phi",
    "particles.count",
    "control.mode",
    "control.value",
    "contact.friction",
    "particles.seed",
)
SUMMARY_OBSERVABLES = (
    "shear_rate",
    "eta_r",
    "N1_eta",
    "N2_eta",
    "N1_tau",
    "N2_tau",
    "pressure",
    "mu_M",
    "J",
    "contacts",
)
STAT_FIELDS = ("mean", "std", "err", "n_eff", "converged")


def summary_columns() -> list:
    """Column names of the summary CSV, in order."""
    columns = ["run", "status", "n_records", "strain_end", "n_steady", *STATE_COLUMNS]
    for name in SUMMARY_OBSERVABLES:
        columns += [f"{name}_{field}" for field in STAT_FIELDS]
    return columns


def summarize_run(run: Run, transient: float = DEFAULT_TRANSIENT, method: str = "blocking") -> dict:
    """One CSV row: the state point and steady-state statistics of each observable."""
    if run.n_records and "strain" not in run.observables:
        raise ValueError(f"{run.path}: no /observables/strain in trajectory.h5")
    strain = np.asarray(run.observables.get("strain", np.zeros(0)), dtype=float)
    steady = steady_mask(strain, transient)
    row = {
        "run": str(run.path),
        "status": run.status,
        "n_records": run.n_records,
        "strain_end": float(strain[-1]) if strain.size else float("nan"),
        "n_steady": int(steady.sum()),
    }
    for column in STATE_COLUMNS:
        row[column] = run.scene_value(column, "")
    for name in SUMMARY_OBSERVABLES:
        values = run.observables.get(name)
        values = np.zeros(0) if values is None else np.asarray(values, dtype=float)[steady]
        stats = describe(values, method=method)
        row[f"{name}_mean"] = stats.mean
        row[f"{name}_std"] = stats.std
        row[f"{name}_err"] = stats.err
        row[f"{name}_n_eff"] = stats.n_eff
        row[f"{name}_converged"] = int(stats.converged)
    return row


def _format(value) -> str:
    if isinstance(value, bool):
        return str(int(value))
    if isinstance(value, float):
        return f"{value:.10g}"
    return str(value)


def write_csv(rows, stream) -> None:
    """Write summary rows as CSV (header first)."""
    writer = csv.writer(stream, lineterminator="\n")
    columns = summary_columns()
    writer.writerow(columns)
    for row in rows:
        writer.writerow([_format(row.get(column, "")) for column in columns])


def _summarize(args) -> int:
    rows = [summarize_run(load_run(d), args.transient, args.method) for d in args.run_dirs]
    if args.csv:
        path = Path(args.csv)
        path.parent.mkdir(parents=True, exist_ok=True)
        with open(path, "w", newline="", encoding="utf-8") as stream:
            write_csv(rows, stream)
        print(f"wrote {path} ({len(rows)} run{'s' if len(rows) != 1 else ''})", file=sys.stderr)
    else:
        buffer = io.StringIO()
        write_csv(rows, buffer)
        sys.stdout.write(buffer.getvalue())
    unconverged = [r["run"] for r in rows if not r["eta_r_converged"]]
    if unconverged:
        print(
            f"note: eta_r error bar not converged (series short for its correlation time) in: "
            f"{', '.join(unconverged)}",
            file=sys.stderr,
        )
    return 0


def _plot_series(args) -> int:
    from .plotting import plot_series

    paths = plot_series(load_run(args.run_dir), args.out, args.transient)
    print("wrote " + ", ".join(map(str, paths)), file=sys.stderr)
    return 0


def _plot_flow_curve(args) -> int:
    from .plotting import plot_flow_curve

    path = Path(args.csv)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such file (a CSV from `summarize --csv`)")
    with open(path, newline="", encoding="utf-8") as stream:
        rows = list(csv.DictReader(stream))
    paths = plot_flow_curve(rows, args.out)
    print("wrote " + ", ".join(map(str, paths)), file=sys.stderr)
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="densus_analysis", description="Analysis of densus runs (docs/analysis.md)."
    )
    commands = parser.add_subparsers(dest="command", required=True)

    summarize = commands.add_parser(
        "summarize", help="steady-state statistics of runs, one CSV row per run"
    )
    summarize.add_argument("run_dirs", nargs="+", metavar="RUN_DIR")
    summarize.add_argument("--transient", type=float, default=DEFAULT_TRANSIENT,
                           help="strain discarded at the start (default %(default)s)")
    summarize.add_argument("--csv", metavar="FILE", help="write the CSV here instead of stdout")
    summarize.add_argument("--method", choices=("blocking", "tau"), default="blocking",
                           help="error-bar estimator (default %(default)s)")
    summarize.set_defaults(handler=_summarize)

    series = commands.add_parser("plot-series", help="eta_r, N1, N2 against strain")
    series.add_argument("run_dir", metavar="RUN_DIR")
    series.add_argument("--out", required=True, help="output .png (or .pdf: PDF and PNG)")
    series.add_argument("--transient", type=float, default=DEFAULT_TRANSIENT,
                        help="strain shaded as transient (default %(default)s)")
    series.set_defaults(handler=_plot_series)

    flow = commands.add_parser("plot-flow-curve", help="<eta_r> against <shear rate>, per phi")
    flow.add_argument("csv", metavar="CSV", help="a CSV written by `summarize`")
    flow.add_argument("--out", required=True, help="output .png (or .pdf: PDF and PNG)")
    flow.set_defaults(handler=_plot_flow_curve)
    return parser


def main(argv=None) -> int:
    """Entry point; errors become one line on stderr and exit status 2."""
    args = build_parser().parse_args(argv)
    if getattr(args, "transient", 0.0) < 0:
        print("densus_analysis: error: --transient must be >= 0", file=sys.stderr)
        return 2
    try:
        return args.handler(args)
    except (OSError, ValueError, KeyError) as error:
        message = error.args[0] if isinstance(error, KeyError) and error.args else error
        print(f"densus_analysis: error: {message}", file=sys.stderr)
        return 2
