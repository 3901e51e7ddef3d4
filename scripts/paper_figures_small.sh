#!/usr/bin/env bash
# The paper's figures from the tiny example sweeps (docs/analysis.md, "Making the paper's
# figures"): summarize runs/figures_small*, then one PNG per figure in docs/figures.
# Run the sweeps first (docs/analysis.md); points still missing are left out with a note.
set -euo pipefail
cd "$(dirname "$0")/../python"
A="/usr/bin/python3 -m densus_analysis"; R=../runs; F=../docs/figures
export MPLBACKEND=Agg
$A summarize --force $R/figures_small --transient 1 --csv $R/dimers.csv
$A summarize --force $R/figures_small_spheres --transient 1 --csv $R/spheres.csv
[ -d $R/figures_small_frictionless ] && $A summarize --force $R/figures_small_frictionless --transient 1 --csv $R/frictionless.csv
$A plot-flow-curve --force $R/dimers.csv $R/spheres.csv --overlay-spheres --out $F/paper_small_fig1_flow_curves.png
$A plot-jamming --force $R/dimers.csv $R/spheres.csv --out $F/paper_small_fig2_jamming.png --fits-csv $R/phiJ.csv || true
$A plot-normal-stress --force $R/dimers.csv --which N1 --out $F/paper_small_fig3_N1.png
$A plot-normal-stress-alpha --force $R/dimers.csv $R/spheres.csv --phi 0.45 --out $F/paper_small_fig4_N_alpha.png
$A plot-normal-stress --force $R/dimers.csv --which N2 --out $F/paper_small_fig5_N2.png
$A plot-mu-stress --force $R/dimers.csv $R/spheres.csv --out $F/paper_small_fig6_mu_stress.png
$A plot-mu-J --force $R/dimers.csv $R/spheres.csv --out $F/paper_small_fig7_mu_J.png
$A plot-order --force $R/dimers.csv --out $F/paper_small_fig8_lambda1.png
$A plot-director --force $R/dimers.csv --phi 0.48 --out $F/paper_small_fig9_director.png
$A plot-angles-phi --force $R/dimers.csv --out $F/paper_small_fig10_angles_phi.png
$A plot-director --force $R/dimers.csv --phi 0.48 --theta axial --out $F/paper_small_fig9_director_axial.png
$A plot-angles-phi --force $R/dimers.csv --theta axial --out $F/paper_small_fig10_angles_phi_axial.png
$A plot-cos-beta --force $R/figures_small/*phi=0.48_value=0.2 $R/figures_small/*phi=0.48_value=10 --transient 1 --out $F/paper_small_fig11_cos_beta.png
[ -f $R/figures_small_switch/summary.json ] && $A plot-switch --force $R/figures_small_switch --out $F/paper_small_fig12_switch.png
if [ -f $R/frictionless.csv ]; then
  $A plot-flow-curve --force $R/frictionless.csv --out $F/paper_small_fig13_frictionless_flow.png
  $A plot-director --force $R/frictionless.csv --phi 0.5 --out $F/paper_small_fig13_frictionless_director.png
fi
