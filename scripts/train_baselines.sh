#!/usr/bin/env bash
# SA-DEM's low-level agent and the three baselines of Sec. V-A on the same object set,
# seed, recipe flags and budget (the paper: 500 000 steps on the single object), each
# resumable by rerunning the same line:
#
#   bash scripts/train_baselines.sh sadem|regress-contact|successive-adhesive|hacman [SET] [RUNS_DIR] [DEMOS]
#   sadem plot curves RUNS_DIR/base_single_* --out curves_baselines.png --level scripted=0.55
#
# sadem: the per-point agent (preset cpu-object); regress-contact: TD3 regressing a contact
# relative to the object and a push, in the same object-centric frame (preset
# regress-object); successive-adhesive: SA-DEM's agent trained without returning between
# steps (Manipulate-v0 adhesive=True, --adhesive); hacman: its observation and
# normalisation (preset hacman-cpu), trained on poke targets only.
#
# DEMOS: a demonstration file (sadem demos build) for SA-DEM's recipe, the same for every
# method: half of every batch from it and a behaviour-cloning term of weight 0.1 (HACman
# keeps the poke episodes; regress-contact sees each demonstrated point as the contact
# naming it; successive-adhesive needs a file built with --adhesive). The run directory
# then ends in _demos.
#
# SET-from-single (e.g. cuboid-from-single): the set SET, each method's networks started
# from its shipped single-object agent (sadem: low_single, the baselines: theirs), 2000
# warm-up steps and an evaluation every 5000 steps; the comparison on a new set at an
# equal wall-clock budget (stop each run with SIGTERM, or `timeout -s TERM 22m`).
set -euo pipefail
method="${1:?usage: train_baselines.sh sadem|regress-contact|successive-adhesive|hacman [SET] [RUNS_DIR] [DEMOS]}"
set_name="${2:-single}"
runs="${3:-runs}"
demos="${4:-}"
case "$method" in
    sadem) flags=(--preset cpu-object --action-type mixed) ;;
    regress-contact) flags=(--preset regress-object --action-type mixed) ;;
    successive-adhesive) flags=(--preset cpu-object --action-type mixed --adhesive) ;;
    hacman) flags=(--preset hacman-cpu --action-type poke) ;;
    *) echo "unknown method '$method'" >&2; exit 2 ;;
esac
objects="$set_name"
evaluation=(--eval-every 10000 --eval-episodes 50)
if [[ "$set_name" == *-from-single ]]; then
    objects="${set_name%-from-single}"
    shipped=(sadem=low_single regress-contact=regress_contact
        successive-adhesive=successive_adhesive hacman=hacman)
    for pair in "${shipped[@]}"; do
        [ "${pair%%=*}" = "$method" ] && init="${pair#*=}"
    done
    flags+=(--init-from "$(dirname "$0")/../src/sadem/checkpoints/$init.zip"
        --learning-starts 2000)
    evaluation=(--eval-every 5000 --eval-episodes 50)
fi
run_dir="$runs/base_${set_name//-/_}_${method//-/_}"
if [ -n "$demos" ]; then
    run_dir="${run_dir}_demos"
    flags+=(--demos "$demos" --demo-ratio 0.5 --bc-weight 0.1)
fi
common=(--objects "$objects" --stiffness mixed --layout fixed --seed 0 --n-envs 1
    --checkpoint-every 5000 "${evaluation[@]}" --total-steps 500000)
if [ -f "$run_dir/latest.json" ]; then
    exec sadem train low --resume "$run_dir" "${common[@]}"
fi
exec sadem train low --out "$run_dir" "${common[@]}" "${flags[@]}" --learning-rate 3e-4 \
    --critic-updates-per-step 0.5
