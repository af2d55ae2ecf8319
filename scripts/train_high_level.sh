#!/usr/bin/env bash
# The high-level agent and its three ablations (paper Sec. V-A, Fig. 7(d)), with the same
# seed and budget: 100 000 Decide-v0 steps on the training set, fixed panels, Table 1's
# high-level column (preset high-cpu), checkpoints every 5000 steps, evaluation of the
# map-predicted success every 5000 steps on 100 validation scenes.
# Rerunning the same line resumes a run where it stopped (SIGTERM / Ctrl-C stop it with a
# checkpoint). Flags after RUNS_DIR go to every run (new and resumed) of the line, e.g.
# `--critic-updates-per-step 0.5 --total-steps 10000` for the four-way comparison at a
# CPU budget.
#
#   bash scripts/train_high_level.sh full [RUNS_DIR [FLAGS...]]
#   bash scripts/train_high_level.sh no-stiffness|no-memory|discrete-reward [RUNS_DIR [FLAGS...]]
#   bash scripts/train_high_level.sh full-object [RUNS_DIR [FLAGS...]]   # preset high-cpu-object
#   sadem plot curves RUNS_DIR/high_full RUNS_DIR/high_no_stiffness RUNS_DIR/high_no_memory \
#       RUNS_DIR/high_discrete_reward --out curves_high.png     # Fig. 7(d)
set -euo pipefail
variant="${1:?usage: train_high_level.sh full|full-object|no-stiffness|no-memory|discrete-reward [RUNS_DIR]}"
runs="${2:-runs}"
shift $(( $# < 2 ? $# : 2 ))
case "$variant" in
    full) variant_flags=() ;;
    full-object) variant_flags=(--preset high-cpu-object) ;;
    no-stiffness|no-memory|discrete-reward) variant_flags=(--ablation "$variant") ;;
    *) echo "unknown variant '$variant'" >&2; exit 2 ;;
esac
run_dir="$runs/high_${variant//-/_}"
common=(--objects train --stiffness mixed --layout fixed --seed 0 --checkpoint-every 5000
    --eval-every 5000 --eval-episodes 100 --total-steps 100000)
if [ -f "$run_dir/latest.json" ]; then
    exec sadem train high --resume "$run_dir" "${common[@]}" "$@"
fi
exec sadem train high --out "$run_dir" "${common[@]}" "${variant_flags[@]}" "$@"
