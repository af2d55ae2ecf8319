#!/usr/bin/env bash
# The training runs behind the shipped low-level checkpoints (issue 4).
# Each run checkpoints model + replay buffer every 5000 steps; rerunning the same line
# continues where it stopped (it resumes when RUN_DIR/latest.json exists). Stop a run with
# SIGTERM (`kill PID`) or Ctrl-C: it ends after the current step and writes a checkpoint.
# Learning rate 3e-4 instead of Table 1's 1e-4: the `cpu` preset's networks are 60x
# smaller than the paper's, and the runs must make progress within a few CPU sessions.
#
#   bash scripts/train_low_level.sh single   # (i) the rectangular box, mixed stiffness and action types
#   bash scripts/train_low_level.sh cuboid   # (ii) the approximate-cuboid set
set -euo pipefail
set_name="${1:?usage: train_low_level.sh single|cuboid [RUNS_DIR]}"
runs="${2:-runs}"
case "$set_name" in
    single) steps=500000 ;;
    cuboid) steps=1000000 ;;
    *) echo "unknown set '$set_name': use single or cuboid" >&2; exit 2 ;;
esac
run_dir="$runs/low_${set_name}"
if [ -f "$run_dir/latest.json" ]; then
    where=(--resume "$run_dir")
else
    where=(--out "$run_dir" --learning-rate 3e-4)
fi
exec sadem train low --preset cpu --objects "$set_name" --stiffness mixed --action-type mixed \
    --layout fixed --total-steps "$steps" --seed 0 --n-envs 1 \
    --checkpoint-every 5000 --eval-every 10000 --eval-episodes 50 "${where[@]}"
