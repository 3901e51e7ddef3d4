"""Command line: summarize runs into a CSV, plot a run's series, and the paper's figures.

    python3 -m densus_analysis summarize RUN_DIR|SWEEP_DIR ... [--transient 5] [--csv out.csv]
    python3 -m densus_analysis ensemble RUN_DIR ... [--transient 5] [--csv out.csv]   (mean over seeds)
    python3 -m densus_analysis findings runs.csv ... [--out findings.md]   (the paper's claims)
    python3 -m densus_analysis plot-series RUN_DIR --out series.png [--transient 5]
    python3 -m densus_analysis plot-flow-curve runs.csv --out flow.png
    python3 -m densus_analysis oscillation RUN_DIR ... [--csv cycles.csv]   (G', G'' per cycle)
    python3 -m densus_analysis plot-oscillation RUN_DIR --out osc.png   (moduli, Lissajous)
    python3 -m densus_analysis plot-oscillation-amplitude RUN_DIR ... --out amp.png
    python3 -m densus_analysis plot-reversal RUN_DIR --out reversal.png
    python3 -m densus_analysis <plot-...> --help     (one subcommand per figure type)
"""

from __future__ import annotations

import argparse
import csv
import io
import json
import os
import sys
from pathlib import Path

import numpy as np

from .reader import TRAJECTORY, Run, load_run
from .statistics import DEFAULT_TRANSIENT, METHODS, axial_unwrap, describe, steady_mask

STATE_COLUMNS = (
    "particles.phi",
    "particles.count",
    "control.mode",
    "control.value",
    "contact.friction",
    "particles.seed",
    "particles.shape",
    "particles.aspect_ratio",
    "dimer.bond",
    "compat.dimer_stress_double_count",
)
# Derived state column: the aspect ratio, 1 for spheres (whose resolved scene still carries
# the default particles.aspect_ratio).
DERIVED_COLUMNS = ("alpha",)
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
    "lambda1",
    "theta",
    "theta_axial",
    "varphi",
)
# Observables outside the record set (docs/output.md, "Series"): dimers only, empty for spheres.
SERIES_OBSERVABLES = {
    "lambda1": "dimers/lambda1",
    "theta": "dimers/theta",
    "varphi": "dimers/phi",
}
STAT_FIELDS = ("mean", "std", "err", "n_eff", "converged")
# A jammed run (summary.json status "jammed", docs/physics/jamming_detection.md): where it
# jammed, and the mean shear rate of the window that showed it, as gamma_dot t0 and as
# gamma_dot eta_f/tau (= 1/eta_r, below the run's jamming.rate_floor). Empty for other runs.
JAMMING_COLUMNS = ("jammed_at_strain", "jamming_shear_rate", "jamming_window_rate")
JAMMED = "jammed"
# Spring dimers: the largest relative deviation of any dimer's aspect ratio from its nominal
# value over the steady records (the paper's check that its springs keep dimers rigid, within
# 3 % at tau/sigma_r = 100). Empty for spheres and rigid dimers, which do not record it.
DEFORMATION_COLUMNS = ("aspect_deviation_max",)
# Provenance, from summary.json's info: the backend that ran the run (the last stretch of a
# resumed one) and the source revision of its binary; empty where the summary has none (a run
# in progress, or written before densus recorded the revision).
PROVENANCE_COLUMNS = ("backend", "source_revision")
# The numerical settings a run was made with: not a state point (ensembles do not group by them),
# but runs from before and after a default moved (scenes/default.toml's CG tolerance, 1e-7 until
# 2026-12-24, then 1e-3) should say which they are.
NUMERICS_COLUMNS = ("solver.tolerance", "integrator.epsilon")
ASPECT_DEVIATION_SERIES = "dimers/aspect_ratio_max_relative_deviation"


def summary_columns() -> list:
    """Column names of the summary CSV, in order."""
    columns = ["run", "status", "n_records", "strain_end", "n_steady", *JAMMING_COLUMNS,
               *STATE_COLUMNS, *DERIVED_COLUMNS, *DEFORMATION_COLUMNS]
    for name in SUMMARY_OBSERVABLES:
        columns += [f"{name}_{field}" for field in STAT_FIELDS]
    return columns + list(NUMERICS_COLUMNS) + list(PROVENANCE_COLUMNS)


def summarize_run(run: Run, transient: float = DEFAULT_TRANSIENT, method: str = "blocking") -> dict:
    """One CSV row: the state point and steady-state statistics of each observable.

    A jammed run has no steady state: its records are the flow slowing down into the jam. Its
    statistics are left empty (NaN, n_steady 0) so that no average, flow curve or fit takes
    them for a flowing state, and the jamming columns say where and how it jammed."""
    if run.n_records and "strain" not in run.observables:
        raise ValueError(f"{run.path}: no /observables/strain in trajectory.h5")
    strain = np.asarray(run.observables.get("strain", np.zeros(0)), dtype=float)
    steady = steady_mask(strain, transient)
    jammed = run.status == JAMMED
    if jammed:
        steady = np.zeros_like(steady)
    row = {
        "run": str(run.path),
        "status": run.status,
        "n_records": run.n_records,
        "strain_end": float(strain[-1]) if strain.size else float("nan"),
        "n_steady": int(steady.sum()),
    }
    values = (run.summary or {}).get("values", {}) if jammed else {}
    stress = float(values.get("jamming_stress", run.scene_value("control.value", float("nan"))))
    rate = float(values.get("jamming_window_rate", float("nan")))
    row["jammed_at_strain"] = float(values.get("jammed_at_strain", float("nan"))) if jammed else ""
    row["jamming_window_rate"] = rate if jammed else ""
    # gamma_dot t0 = (gamma_dot eta_f/tau) (tau/sigma_r), PHYSICS.md §1.2
    row["jamming_shear_rate"] = rate * stress if jammed else ""
    for column in (*STATE_COLUMNS, *NUMERICS_COLUMNS):
        row[column] = run.scene_value(column, "")
    row["alpha"] = run_alpha(run)
    row["aspect_deviation_max"] = aspect_deviation_max(run, steady)
    for name in SUMMARY_OBSERVABLES:
        values = steady_values(run, name, steady)
        stats = describe(values, method=method)
        row[f"{name}_mean"] = stats.mean
        row[f"{name}_std"] = stats.std
        row[f"{name}_err"] = stats.err
        row[f"{name}_n_eff"] = stats.n_eff
        row[f"{name}_converged"] = int(stats.converged)
    info = (run.summary or {}).get("info", {})
    for column in PROVENANCE_COLUMNS:
        row[column] = str(info.get(column, ""))
    return row


def run_alpha(run: Run) -> float:
    """Aspect ratio α of a run: 1 for spheres, particles.aspect_ratio for dimers."""
    if run.scene_value("particles.shape", "sphere") != "dimer":
        return 1.0
    return float(run.scene_value("particles.aspect_ratio", float("nan")))


def aspect_deviation_max(run: Run, steady: np.ndarray):
    """Largest recorded max |alpha_meas/alpha - 1| over the steady records; "" without the series."""
    series = run.series.get(ASPECT_DEVIATION_SERIES)
    if series is None or run.n_records == 0:
        return ""
    values = np.asarray(series.value, dtype=float)[np.isin(series.step, run.step[steady])]
    values = values[np.isfinite(values)]
    return float(values.max()) if values.size else ""


def steady_values(run: Run, name: str, steady: np.ndarray) -> np.ndarray:
    """The steady-state values of an observable: a record-set array cut by `steady`, or a
    series (lambda1, theta, varphi) taken at the steps of the steady records. theta_axial: the
    steady theta values next to their axial mean (statistics.axial_unwrap), whose plain mean is
    the mean orientation also near the flow axis."""
    if name == "theta_axial":
        return axial_unwrap(steady_values(run, "theta", steady))
    if name in SERIES_OBSERVABLES:
        series = run.series.get(SERIES_OBSERVABLES[name])
        if series is None or run.n_records == 0:
            return np.zeros(0)
        keep = np.isin(series.step, run.step[steady])
        return np.asarray(series.value, dtype=float)[keep]
    values = run.observables.get(name)
    return np.zeros(0) if values is None else np.asarray(values, dtype=float)[steady]


def expand_run_dirs(paths) -> tuple:
    """Run directories from the arguments: a sweep directory (holding sweep.json and no
    trajectory.h5) stands for its points in sweep order. Returns (run dirs, points of a
    sweep without a trajectory.h5 yet)."""
    dirs, missing = [], []
    for arg in paths:
        path = Path(arg)
        index = path / "sweep.json"
        if path.is_dir() and index.is_file() and not (path / TRAJECTORY).exists():
            try:
                points = json.loads(index.read_text(encoding="utf-8"))["points"]
            except (json.JSONDecodeError, KeyError, TypeError) as error:
                raise ValueError(f"{index}: not a sweep index ({error})") from None
            for point in points:
                point_dir = path / point["directory"]
                (dirs if (point_dir / TRAJECTORY).is_file() else missing).append(point_dir)
        else:
            dirs.append(path)
    return dirs, missing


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
    run_dirs, missing = expand_run_dirs(args.run_dirs)
    if missing:
        print(f"note: {len(missing)} sweep point(s) without trajectory.h5 yet, left out: "
              f"{', '.join(map(str, missing))}", file=sys.stderr)
    if not run_dirs:
        raise ValueError("no run with a trajectory.h5 to summarize")
    rows = [summarize_run(load_run(d), args.transient, args.method) for d in run_dirs]
    buffer = io.StringIO()
    write_csv(rows, buffer)
    if args.csv:
        write_text(args.csv, buffer.getvalue())
        print(f"wrote {args.csv} ({len(rows)} run{'s' if len(rows) != 1 else ''})", file=sys.stderr)
    else:
        sys.stdout.write(buffer.getvalue())
    jammed = [r["run"] for r in rows if r["status"] == JAMMED]
    if jammed:
        print(f"note: jammed (the flow stopped under the applied stress; no steady state, empty "
              f"statistics, status jammed): {', '.join(jammed)}", file=sys.stderr)
    unconverged = [r["run"] for r in rows if not r["eta_r_converged"] and r["status"] != JAMMED]
    if unconverged:
        print(
            f"note: eta_r error bar not converged (series short for its correlation time) in: "
            f"{', '.join(unconverged)} (shear them further: densus run --resume RUN --end-strain S, or for a sweep's points "
            f"a larger integrator.end_strain in the sweep file and the same densus sweep, docs/sweeps.md)",
            file=sys.stderr,
        )
    return 0


def _ensemble(args) -> int:
    from .ensemble import ensemble_columns, ensemble_rows

    run_dirs, _ = expand_run_dirs(args.run_dirs)
    if not run_dirs:
        raise ValueError("no run with a trajectory.h5 to average")
    rows = [summarize_run(load_run(d), args.transient, args.method) for d in run_dirs]
    observables = [o for o in SUMMARY_OBSERVABLES if o not in ("theta", "theta_axial", "varphi")]
    groups = ensemble_rows(rows, observables)
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    columns = ensemble_columns(observables)
    writer.writerow(columns)
    for row in groups:
        writer.writerow([_format(row.get(c, "")) for c in columns])
    if args.csv:
        write_text(args.csv, buffer.getvalue())
        print(f"wrote {args.csv} ({len(groups)} state point{'s' if len(groups) != 1 else ''})", file=sys.stderr)
    else:
        sys.stdout.write(buffer.getvalue())
    single = [r["runs"] for r in groups if r["n_runs"] < 2]
    if single:
        print(f"note: one run only (no seed error bar) for: {', '.join(single)}", file=sys.stderr)
    return 0


def _findings(args) -> int:
    from . import findings, tables

    rows = []
    for path in args.csv:
        rows += tables.read_rows(path)
    if not rows:
        raise ValueError("no rows in " + ", ".join(args.csv))
    table = findings.Table(rows, args.friction, args.bond)
    text = findings.markdown(findings.evaluate_table(table))
    if table.unfinished:
        print(f"note: {len(table.unfinished)} run(s) not finished, left out: "
              f"{', '.join(table.unfinished)}", file=sys.stderr)
    if table.duplicates:
        print(f"note: {len(table.duplicates)} run(s) repeat the seed of another run of their point "
              f"(one realisation; the longer counts), left out: {', '.join(table.duplicates)}",
              file=sys.stderr)
    if args.out:
        write_text(args.out, text)
        print(f"wrote {args.out}", file=sys.stderr)
    else:
        sys.stdout.write(text)
    return 0


def _plot_series(args) -> int:
    from .plotting import plot_series

    paths = plot_series(load_run(args.run_dir), args.out, args.transient)
    print("wrote " + ", ".join(map(str, paths)), file=sys.stderr)
    return 0


def _table_rows(args) -> list:
    """The rows of every CSV given, concatenated, then filtered by --where."""
    from . import tables

    rows = []
    for path in args.csv:
        rows += tables.read_rows(path)
    return tables.select(rows, args.where or [])


def write_text(path, text: str) -> None:
    """Write a text output whole or not at all: a temporary file beside it, then a rename, so a
    failure (a full disk) leaves the previous file as it was."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    temporary = path.with_name(f".{path.name}.tmp")
    try:
        temporary.write_text(text, encoding="utf-8")
        os.replace(temporary, path)
    finally:
        temporary.unlink(missing_ok=True)


def output_paths(args) -> list:
    """The files the command would write: its output options (`outputs`) that are set, and the
    PNG that goes beside a PDF figure."""
    paths = []
    for name in getattr(args, "outputs", ()):
        value = getattr(args, name, None)
        if value:
            paths.append(Path(value))
            if name == "out" and paths[-1].suffix.lower() == ".pdf":
                paths.append(paths[-1].with_suffix(".png"))
    return paths


def refuse_overwrite(args) -> None:
    """An existing output is replaced only with --force, checked before anything is read."""
    if not getattr(args, "force", False):
        for path in output_paths(args):
            if path.exists():
                raise ValueError(f"{path}: exists (pass --force to overwrite)")


def _save(fig, out) -> int:
    from .plotting import save_figure

    paths = save_figure(fig, out)
    print("wrote " + ", ".join(map(str, paths)), file=sys.stderr)
    return 0


def _plot_flow_curve(args) -> int:
    from .figures import figure_flow_curve

    fig, _ = figure_flow_curve(_table_rows(args), args.errorbar, args.overlay_spheres)
    return _save(fig, args.out)


def _plot_normal_stress(args) -> int:
    from .figures import figure_normal_stress

    fig, _ = figure_normal_stress(_table_rows(args), args.which, args.errorbar, args.inset,
                                  args.overlay_spheres)
    return _save(fig, args.out)


def _plot_normal_stress_alpha(args) -> int:
    from .figures import figure_normal_stress_alpha

    fig, data = figure_normal_stress_alpha(_table_rows(args), args.phi, args.tau, args.errorbar)
    print(f"phi = {args.phi:g}, tau/sigma_r = {', '.join(f'{t:g}' for t in data['taus'])}",
          file=sys.stderr)
    return _save(fig, args.out)


def _plot_mu_stress(args) -> int:
    from .figures import figure_mu_stress

    fig, _ = figure_mu_stress(_table_rows(args), args.errorbar)
    return _save(fig, args.out)


def _plot_mu_J(args) -> int:
    from .figures import figure_mu_J

    fig, data = figure_mu_J(_table_rows(args), args.low_max, args.high_min, args.errorbar)
    for a, entry in data.items():
        for name, bound in (("low", f"<= {entry['low_max']:g}"), ("high", f">= {entry['high_min']:g}")):
            fit = entry[name]
            text = ("fewer than 3 points, not fitted" if fit is None else
                    f"mu_c = {fit.mu_c:.4g} +- {fit.mu_c_err:.2g}, c = {fit.c:.4g} +- {fit.c_err:.2g}")
            print(f"alpha = {a:g}, tau/sigma_r {bound}: {text}", file=sys.stderr)
    return _save(fig, args.out)


def _plot_jamming(args) -> int:
    from .figures import figure_jamming, jamming_table

    fig, data = figure_jamming(_table_rows(args), args.low_max, args.high_min)
    table = jamming_table(data)
    buffer = io.StringIO()
    if table:
        writer = csv.DictWriter(buffer, fieldnames=list(table[0]), lineterminator="\n")
        writer.writeheader()
        for row in table:
            writer.writerow({k: _format(v) for k, v in row.items()})
    if args.fits_csv:
        write_text(args.fits_csv, buffer.getvalue())
        print(f"wrote {args.fits_csv}", file=sys.stderr)
    sys.stdout.write(buffer.getvalue())
    return _save(fig, args.out)


def _plot_order(args) -> int:
    from .figures import figure_order

    fig, _ = figure_order(_table_rows(args), args.errorbar)
    return _save(fig, args.out)


def _plot_director(args) -> int:
    from .figures import figure_director

    fig, _ = figure_director(_table_rows(args), args.phi, args.errorbar, args.theta)
    return _save(fig, args.out)


def _plot_angles_phi(args) -> int:
    from .figures import figure_angles_phi

    fig, _ = figure_angles_phi(_table_rows(args), args.tau_low, args.tau_high, args.errorbar,
                               args.theta)
    return _save(fig, args.out)


def _plot_cos_beta(args) -> int:
    from .figures import figure_cos_beta

    run_dirs, missing = expand_run_dirs(args.run_dirs)
    if missing:
        print(f"note: {len(missing)} point(s) without trajectory.h5 left out", file=sys.stderr)
    runs = [load_run(d) for d in run_dirs]
    fig, _ = figure_cos_beta(runs, args.transient)
    return _save(fig, args.out)


def _plot_switch(args) -> int:
    from .figures import figure_switch

    fig, _ = figure_switch(load_run(args.run_dir))
    return _save(fig, args.out)


def _load_oscillations(paths) -> list:
    from .protocols import read_oscillation

    run_dirs, _ = expand_run_dirs(paths)
    if not run_dirs:
        raise ValueError("no run with a trajectory.h5")
    pairs = []
    for d in run_dirs:
        run = load_run(d)
        osc = read_oscillation(run)
        if osc is None:
            raise ValueError(f"{d}: no /oscillation in trajectory.h5 (the run had no [oscillation])")
        if osc.n_cycles == 0:
            raise ValueError(f"{d}: no completed oscillation cycle yet")
        pairs.append((run, osc))
    return pairs


def _oscillation(args) -> int:
    from .protocols import CYCLE_COLUMNS, cycle_rows

    rows = []
    for run, osc in _load_oscillations(args.run_dirs):
        rows += cycle_rows(run, osc)
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(CYCLE_COLUMNS)
    for row in rows:
        writer.writerow([_format(row[c]) for c in CYCLE_COLUMNS])
    if args.csv:
        write_text(args.csv, buffer.getvalue())
        print(f"wrote {args.csv} ({len(rows)} cycles)", file=sys.stderr)
    else:
        sys.stdout.write(buffer.getvalue())
    return 0


def _plot_oscillation(args) -> int:
    from .figures import figure_oscillation

    (run, osc), = _load_oscillations([args.run_dir])
    fig, _ = figure_oscillation(run, osc, args.cycle)
    return _save(fig, args.out)


def _plot_oscillation_amplitude(args) -> int:
    from .figures import figure_oscillation_amplitude
    from .protocols import amplitude_sweep

    pairs = _load_oscillations(args.run_dirs)
    points = amplitude_sweep(pairs, args.skip_cycles)
    for p in points:
        print(f"{p['run']}: strain amplitude {p['strain_amplitude']:.4g}, G' {p['G_storage']:.4g}, "
              f"G'' {p['G_loss']:.4g} ({p['cycles']} cycles)", file=sys.stderr)
    fig, _ = figure_oscillation_amplitude(points, pairs[0][0])
    return _save(fig, args.out)


def _plot_reversal(args) -> int:
    from .figures import figure_reversal
    from .protocols import reversal_transient

    run = load_run(args.run_dir)
    transient = reversal_transient(run)
    print(f"{args.run_dir}: eta_r before the reversal {transient.eta_steady_before:.4g}, "
          f"minimum after it {transient.eta_min:.4g} at strain {transient.strain_at_min:.3g} "
          "since the reversal", file=sys.stderr)
    fig, _ = figure_reversal(run, transient)
    return _save(fig, args.out)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="densus_analysis", description="Analysis of densus runs (docs/analysis.md)."
    )
    commands = parser.add_subparsers(dest="command", required=True)

    def writes(sub, *options):
        """The options that name files the command writes; --force lets it replace them."""
        sub.add_argument("--force", action="store_true",
                         help="overwrite the output file(s) if they exist")
        sub.set_defaults(outputs=options)

    def figure_out(sub):
        sub.add_argument("--out", required=True, help="output .png (or .pdf: PDF and PNG)")
        writes(sub, "out")

    summarize = commands.add_parser(
        "summarize", help="steady-state statistics of runs, one CSV row per run"
    )
    summarize.add_argument("run_dirs", nargs="+", metavar="RUN_DIR",
                           help="run directories, or a sweep directory (with sweep.json) "
                                "for all its points")
    summarize.add_argument("--transient", type=float, default=DEFAULT_TRANSIENT,
                           help="strain discarded at the start (default %(default)s)")
    summarize.add_argument("--csv", metavar="FILE", help="write the CSV here instead of stdout")
    writes(summarize, "csv")
    summarize.add_argument("--method", choices=METHODS, default="blocking",
                           help="error-bar estimator; auto: blocking where it finds its plateau, else the "
                                "larger of blocking and Sokal's tau_int (default %(default)s)")
    summarize.set_defaults(handler=_summarize)

    ensemble = commands.add_parser(
        "ensemble", help="average runs of one state point over seeds, error bar from their spread"
    )
    ensemble.add_argument("run_dirs", nargs="+", metavar="RUN_DIR")
    ensemble.add_argument("--transient", type=float, default=DEFAULT_TRANSIENT,
                          help="strain discarded at the start of each run (default %(default)s)")
    ensemble.add_argument("--method", choices=METHODS, default="blocking",
                          help="per-run error-bar estimator, as for summarize (default %(default)s)")
    ensemble.add_argument("--csv", metavar="FILE", help="write the CSV here instead of stdout")
    writes(ensemble, "csv")
    ensemble.set_defaults(handler=_ensemble)

    found = commands.add_parser(
        "findings", help="the paper's findings checked against summary CSVs: a Markdown table "
                         "of what was measured and a verdict for each (docs/paper.md)")
    found.add_argument("csv", nargs="+", metavar="CSV", help="CSVs written by `summarize --csv`")
    found.add_argument("--friction", type=float, default=0.5,
                       help="contact.friction of the rows to use (default %(default)s, the paper's)")
    found.add_argument("--bond", choices=("spring", "rigid"), default="spring",
                       help="dimer.bond of the dimer rows to use (default %(default)s, the paper's)")
    found.add_argument("--out", metavar="FILE", help="write the table here instead of stdout")
    writes(found, "out")
    found.set_defaults(handler=_findings)

    series = commands.add_parser("plot-series", help="eta_r, N1, N2 against strain")
    series.add_argument("run_dir", metavar="RUN_DIR")
    figure_out(series)
    series.add_argument("--transient", type=float, default=DEFAULT_TRANSIENT,
                        help="strain shaded as transient (default %(default)s)")
    series.set_defaults(handler=_plot_series)

    def table_command(name, help_text, figure, handler):
        sub = commands.add_parser(
            name, help=help_text,
            description=f"{help_text}. Reproduces {figure} of the paper (docs/analysis.md).")
        sub.add_argument("csv", nargs="+", metavar="CSV",
                         help="CSV files written by `summarize --csv` (rows concatenated)")
        figure_out(sub)
        sub.add_argument("--where", action="append", metavar="COLUMN=VALUE",
                         help="keep only rows with this column value (numbers compared as "
                              "numbers; `alpha` is the aspect ratio, 1 for spheres); repeatable")
        sub.add_argument("--errorbar", choices=("std", "err", "none"), default="std",
                         help="std: standard deviation of the steady-state series (the "
                              "paper's error bars, default); err: correlation-corrected "
                              "standard error of the mean; none")
        sub.set_defaults(handler=handler)
        return sub

    def branch_bounds(sub, low_help, high_help):
        """--low-max and --high-min: the stresses of the frictionless and frictional branches."""
        sub.add_argument("--low-max", type=float, metavar="TAU", help=low_help)
        sub.add_argument("--high-min", type=float, metavar="TAU", help=high_help)

    flow = table_command("plot-flow-curve",
                         "<eta_r> against <shear rate>, one panel per alpha, one curve per phi",
                         "Fig. 1 (and Fig. 13, left)", _plot_flow_curve)
    flow.add_argument("--overlay-spheres", action="store_true",
                      help="draw spheres (alpha = 1) as dashed lines in the first dimer panel "
                           "instead of a panel of their own")

    normal = table_command("plot-normal-stress",
                           "N/(eta_f gdot) against tau/sigma_r with an inset of N/tau",
                           "Fig. 3 (N1) and Fig. 5 (N2)", _plot_normal_stress)
    normal.add_argument("--which", choices=("N1", "N2"), default="N1",
                        help="first or second normal stress difference (default %(default)s)")
    normal.add_argument("--inset", default="lower left",
                        choices=("lower left", "lower right", "upper left", "upper right", "none"),
                        help="where the N/tau inset goes, or none (default %(default)s)")
    normal.add_argument("--overlay-spheres", action="store_true",
                        help="spheres as dashed lines in the first dimer panel")

    alpha = table_command("plot-normal-stress-alpha",
                          "N1/tau and N2/tau against the aspect ratio at one phi",
                          "Fig. 4", _plot_normal_stress_alpha)
    alpha.add_argument("--phi", type=float, default=0.5,
                       help="volume fraction (default %(default)s)")
    alpha.add_argument("--tau", type=float, action="append",
                       help="tau/sigma_r of a curve, repeatable (default: the smallest and "
                            "the largest at that phi; the paper: 0.2 and 100)")

    table_command("plot-mu-stress", "mu_M against tau/sigma_r", "Fig. 6", _plot_mu_stress)

    mu_j = table_command("plot-mu-J",
                         "mu_M against J with the fits mu_M = mu_c + c J^(1/2) of both branches",
                         "Fig. 7", _plot_mu_J)
    branch_bounds(mu_j, "low-stress branch: rows with tau/sigma_r <= TAU (default: the "
                        "smallest tau of each panel)",
                  "high-stress branch: rows with tau/sigma_r >= TAU (default: the largest tau "
                  "of each panel)")

    jam = table_command("plot-jamming",
                        "eta_min and eta_max against phi with the fits eta ~ (phi_J - phi)^-2",
                        "Fig. 2", _plot_jamming)
    branch_bounds(jam, "eta_min only over tau/sigma_r <= TAU (default: every stress of the curve)",
                  "eta_max only over tau/sigma_r >= TAU (default: every stress; set it when some "
                  "fractions ran at low stress only)")
    jam.add_argument("--fits-csv", metavar="FILE",
                     help="also write the phi_J^0, phi_J^1 table here (it goes to stdout anyway)")
    jam.set_defaults(outputs=("out", "fits_csv"))

    table_command("plot-order", "nematic order lambda1 against tau/sigma_r", "Fig. 8",
                  _plot_order)

    director = table_command("plot-director",
                             "director angles theta and varphi against tau/sigma_r at one phi",
                             "Fig. 9 (and Fig. 13, right)", _plot_director)
    director.add_argument("--phi", type=float, default=0.5,
                          help="volume fraction (default %(default)s)")
    theta_help = ("plain: the mean of the [0, pi] values (PHYSICS.md §12, the default); axial: "
                  "their axial mean (column theta_axial), which stays meaningful for a director "
                  "near the flow axis, where plain means come out near pi/2")
    director.add_argument("--theta", choices=("plain", "axial"), default="plain", help=theta_help)

    angles = table_command("plot-angles-phi",
                           "varphi at a low stress and theta at a high stress against phi",
                           "Fig. 10", _plot_angles_phi)
    angles.add_argument("--tau-low", type=float, metavar="TAU",
                        help="stress of the varphi panel (default: the smallest; the paper: 0.2)")
    angles.add_argument("--tau-high", type=float, metavar="TAU",
                        help="stress of the theta panel (default: the largest; the paper: 100)")
    angles.add_argument("--theta", choices=("plain", "axial"), default="plain", help=theta_help)

    beta = commands.add_parser(
        "plot-cos-beta", help="P(cos beta) of dimer runs, one panel per alpha",
        description="The interlocking distribution P(cos beta), summed over the steady "
                    "records of each run. Reproduces Fig. 11 of the paper (docs/analysis.md).")
    beta.add_argument("run_dirs", nargs="+", metavar="RUN_DIR",
                      help="dimer run directories, or a sweep directory for all its points")
    figure_out(beta)
    beta.add_argument("--transient", type=float, default=DEFAULT_TRANSIENT,
                      help="strain discarded at the start (default %(default)s)")
    beta.set_defaults(handler=_plot_cos_beta)

    switch = commands.add_parser(
        "plot-switch", help="eta_r, lambda1, theta and varphi against strain across stages",
        description="The strain series of a run with [[stages]] (a stress switch), the stage "
                    "changes marked. Reproduces Fig. 12 of the paper (docs/analysis.md).")
    switch.add_argument("run_dir", metavar="RUN_DIR")
    figure_out(switch)
    switch.set_defaults(handler=_plot_switch)

    osc = commands.add_parser(
        "oscillation", help="G', G'' and the amplitudes of every cycle of oscillatory runs (CSV)",
        description="One CSV row per completed cycle of runs with [oscillation] "
                    "(docs/physics/oscillatory_shear.md): strain and stress amplitudes, the "
                    "first-harmonic storage and loss moduli G', G'' (code units F0/a^2), "
                    "eta'_r = G''/(eta_f omega) and tan delta = G''/G'.")
    osc.add_argument("run_dirs", nargs="+", metavar="RUN_DIR",
                     help="run directories, or a sweep directory for all its points")
    osc.add_argument("--csv", metavar="FILE", help="write the CSV here instead of stdout")
    writes(osc, "csv")
    osc.set_defaults(handler=_oscillation)

    plot_osc = commands.add_parser(
        "plot-oscillation", help="G', G'' against cycle and the Lissajous curves of one run")
    plot_osc.add_argument("run_dir", metavar="RUN_DIR")
    figure_out(plot_osc)
    plot_osc.add_argument("--cycle", type=int, default=-1,
                          help="cycle of the Lissajous curves (default: the last)")
    plot_osc.set_defaults(handler=_plot_oscillation)

    amp = commands.add_parser(
        "plot-oscillation-amplitude", help="G', G'' against the strain amplitude, one run per amplitude")
    amp.add_argument("run_dirs", nargs="+", metavar="RUN_DIR",
                     help="oscillatory runs (or a sweep directory) at one state point, "
                          "differing in oscillation.amplitude")
    figure_out(amp)
    amp.add_argument("--skip-cycles", type=int, default=1,
                     help="cycles left out at the start of each run (default %(default)s)")
    amp.set_defaults(handler=_plot_oscillation_amplitude)

    rev = commands.add_parser(
        "plot-reversal", help="eta_r against the strain since the shear reversal",
        description="The viscosity transient of a run whose [[stages]] reverse the shear "
                    "(docs/physics/shear_reversal.md): eta_r before the reversal against the "
                    "strain to it, and after it against the strain since it.")
    rev.add_argument("run_dir", metavar="RUN_DIR")
    figure_out(rev)
    rev.set_defaults(handler=_plot_reversal)
    return parser


def main(argv=None) -> int:
    """Entry point; errors become one line on stderr and exit status 2."""
    args = build_parser().parse_args(argv)
    if getattr(args, "transient", 0.0) < 0:
        print("densus_analysis: error: --transient must be >= 0", file=sys.stderr)
        return 2
    try:
        refuse_overwrite(args)
        return args.handler(args)
    except (OSError, ValueError, KeyError) as error:
        message = error.args[0] if isinstance(error, KeyError) and error.args else error
        print(f"densus_analysis: error: {message}", file=sys.stderr)
        return 2
