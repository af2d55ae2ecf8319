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
#
# full-object: the full agent with its environment cloud in the object's frame (preset
# high-cpu-object). full-object-search: as full-object, and the decision search's
# decisions (2000 training-set scenes, built first, resumable) in half of every batch with
# a behaviour-cloning term on the actor and DQfD's large-margin term on the critics.
#
#   bash scripts/train_high_level.sh full-object|full-object-search [RUNS_DIR [FLAGS...]]
#   sadem plot curves RUNS_DIR/high_full RUNS_DIR/high_no_stiffness RUNS_DIR/high_no_memory \
#       RUNS_DIR/high_discrete_reward --out curves_high.png     # Fig. 7(d)
set -euo pipefail
variant="${1:?usage: train_high_level.sh full|full-object|full-object-search|no-stiffness|no-memory|discrete-reward [RUNS_DIR]}"
runs="${2:-runs}"
shift $(( $# < 2 ? $# : 2 ))
case "$variant" in
    full) variant_flags=() ;;
    full-object) variant_flags=(--preset high-cpu-object) ;;
    full-object-search)
        demos="$runs/demos_high_train_search.npz"
        sadem demos build --out "$demos" --policy search --objects train --episodes 2000 \
            --n-env-points 256 --no-progress
        variant_flags=(--preset high-cpu-object --demos "$demos" --demo-ratio 0.5
            --bc-weight 0.5 --margin-weight 1.0) ;;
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
