#!/usr/bin/env bash
# The training runs behind the shipped low-level checkpoints (issue 4).
# Each run checkpoints model + replay buffer every 5000 steps; rerunning the same line
# continues where it stopped (it resumes when RUN_DIR/latest.json exists). Stop a run with
# SIGTERM (`kill PID`) or Ctrl-C: it ends after the current step and writes a checkpoint.
#
# Two phases:
#   1. Table 1's update ratio (2 critic + 0.5 actor updates per env step) up to the step
#      at which each run was switched (single: 127 362, cuboid: 94 193 steps);
#   2. then 0.5 critic + 0.125 actor updates per env step. An update costs 18x an env
#      step on this CPU, so this makes 3x the env steps in the same time; the A/B that
#      chose it is in benchmarks/RESULTS_train.md.
# Learning rate 3e-4 instead of Table 1's 1e-4: the `cpu` preset's networks are 60x
# smaller than the paper's, and the runs must make progress within a few CPU sessions.
#
#   bash scripts/train_low_level.sh single   # (i) the rectangular box, mixed stiffness and action types
#   bash scripts/train_low_level.sh cuboid   # (ii) the approximate-cuboid set
set -euo pipefail
set_name="${1:?usage: train_low_level.sh single|cuboid [RUNS_DIR]}"
runs="${2:-runs}"
case "$set_name" in
    single) steps=500000; switch=127362 ;;
    cuboid) steps=1000000; switch=94193 ;;
    *) echo "unknown set '$set_name': use single or cuboid" >&2; exit 2 ;;
esac
run_dir="$runs/low_${set_name}"
common=(--preset cpu --objects "$set_name" --stiffness mixed --action-type mixed
    --layout fixed --seed 0 --n-envs 1 --checkpoint-every 5000 --eval-every 10000
    --eval-episodes 50)

done_steps() {
    python -c 'import json, sys; print(json.load(open(sys.argv[1]))["steps"])' "$run_dir/latest.json"
}

if [ ! -f "$run_dir/latest.json" ]; then
    sadem train low "${common[@]}" --out "$run_dir" --learning-rate 3e-4 --total-steps "$switch"
elif [ "$(done_steps)" -lt "$switch" ]; then
    sadem train low "${common[@]}" --resume "$run_dir" --total-steps "$switch"
fi
# Stopped during phase 1 (SIGTERM, Ctrl-C): stop here too; rerunning goes on.
[ "$(done_steps)" -ge "$switch" ] || exit 0
exec sadem train low "${common[@]}" --resume "$run_dir" --total-steps "$steps" \
    --critic-updates-per-step 0.5
