#!/usr/bin/env bash
# The training runs behind the shipped low-level checkpoints.
# Each run checkpoints model + replay buffer every 5000 steps; rerunning the same line
# continues where it stopped (it resumes when RUN_DIR/latest.json exists). Stop a run with
# SIGTERM (`kill PID`) or Ctrl-C: it ends after the current step and writes a checkpoint.
#
# Two phases:
#   1. Table 1's update ratio (2 critic + 0.5 actor updates per env step) up to the step
#      at which each run was switched (single: 127 362, cuboid: 94 193 steps);
#   2. then 0.5 critic + 0.125 actor updates per env step. An update costs 18x an env
#      step on this CPU, so this makes 3x the env steps in the same time; the A/B that
#      chose it is in docs/history.md.
# Learning rate 3e-4 instead of Table 1's 1e-4: the `cpu` preset's networks are 60x
# smaller than the paper's, and the runs must make progress within a few hours of CPU.
#
# cuboid-from-single: the cuboid set again, its networks started from the single-object
# run's 300 000-step checkpoint (a curriculum; the cuboid run from scratch stayed at
# 2-9 % on validation from 40 k to 190 k steps), 2000 warm-up steps, 0.5 + 0.125 throughout.
#
# single-demos, cuboid-demos, train-demos: the recipe chosen by the A/Bs of
# docs/history.md: the object-centric frame (preset cpu-object) and the
# scripted strategies' successful episodes in half of every batch with a behaviour-cloning
# term (demonstrations built first, 2000 scenes of the set, resumable too).
#
#   bash scripts/train_low_level.sh single   # (i) the rectangular box, mixed stiffness and action types
#   bash scripts/train_low_level.sh cuboid   # (ii) the approximate-cuboid set
#   bash scripts/train_low_level.sh cuboid-from-single   # (ii) from (i)'s 300 k checkpoint
#   bash scripts/train_low_level.sh single-demos|cuboid-demos|train-demos
#
# single-lookahead, cuboid-lookahead, train-lookahead: the same recipe with the
# demonstrations of the lookahead demonstrator (the scripted strategies improved by
# simulated rollouts; 1000 scenes of the set, about as many transitions as the scripted
# strategies keep from 2000).
#
#   bash scripts/train_low_level.sh single-lookahead|cuboid-lookahead|train-lookahead
#
# single-search, cuboid-search, train-search: as SET-lookahead, and the replay buffer
# starts with the lookahead's search transitions (the first step of each of its rollouts:
# a searched state's outcomes of up to 17 different actions).
#
#   bash scripts/train_low_level.sh single-search|cuboid-search|train-search
#
# single-margin, cuboid-margin, train-margin: as SET-lookahead, plus DQfD's large-margin
# term on the critics for the demonstration half of every batch, at weight 0.1.
#
#   bash scripts/train_low_level.sh single-margin|cuboid-margin|train-margin
#
# single-stiffness, cuboid-stiffness, train-stiffness: as SET-margin, with an agent that
# observes the object's stiffness (preset cpu-object-stiffness: Manipulate-v0's softness
# key conditions the critic; the demonstrations are recorded with it).
#
#   bash scripts/train_low_level.sh single-stiffness|cuboid-stiffness|train-stiffness
#
# cuboid-stiffness-from-single, train-stiffness-from-single: as SET-stiffness, the
# networks started from the shipped low_single (single-stiffness's 110-200 k weight
# average) with 2000 warm-up steps instead of training from scratch.
#
#   bash scripts/train_low_level.sh cuboid-stiffness-from-single|train-stiffness-from-single
#
# single-corrections, cuboid-corrections, train-corrections: as SET-stiffness-from-single,
# and the demonstrations pooled with the lookahead's corrections at the states the
# shipped low_single reaches on 400 scenes of the set (sadem demos build --policy
# corrections: DAgger's labelling, searched at every step of its episodes).
#
#   bash scripts/train_low_level.sh single-corrections|cuboid-corrections|train-corrections
#
# single-imitation, cuboid-imitation, train-imitation: imitation alone, one DAgger round.
# The lookahead's demonstrations (as SET-stiffness); a student imitating them (sadem train
# imitate, 10 000 updates); the lookahead's corrections at the states that student reaches
# on 400 scenes; a second student imitating both files, which is the result
# (RUNS_DIR/imitation_SET_1/checkpoints/model_0.zip; the shipped low_single is this
# chain's second student on the single object). The second student also reads the
# scripted strategies' proposal at every point (preset cpu-object-stiffness-hint); the
# first does not. About 45-55 minutes of one core.
#
#   bash scripts/train_low_level.sh single-imitation|cuboid-imitation|train-imitation
#
# single-imitation-rl, cuboid-imitation-rl, train-imitation-rl: SET-imitation, then
# SET-corrections' RL recipe started from the second student, with both files as its
# demonstrations (RUNS_DIR/low_SET_imitation). From a student without the scripted
# proposal and from one that reads it, the RL step lost instead of adding (the latter
# 0.031 in 55 minutes; docs/history.md), so the shipped agent is the student.
#
#   bash scripts/train_low_level.sh single-imitation-rl|cuboid-imitation-rl|train-imitation-rl
set -euo pipefail
set_name="${1:?usage: train_low_level.sh single|cuboid|cuboid-from-single|SET-demos|SET-lookahead|SET-search|SET-margin|SET-stiffness|SET-stiffness-from-single|SET-corrections|SET-imitation|SET-imitation-rl (SET: single, cuboid, train; from-single: cuboid, train) [RUNS_DIR]}"
runs="${2:-runs}"
rl_flags=(--stiffness mixed --action-type mixed --layout fixed --seed 0 --n-envs 1
    --checkpoint-every 5000 --eval-every 10000 --eval-episodes 50 --total-steps 500000)
rl_recipe=(--learning-rate 3e-4 --critic-updates-per-step 0.5 --demo-ratio 0.5 --bc-weight 0.1)
stiffness_demos() {  # OUT: the lookahead's demonstrations on 1000 scenes of $objects
    sadem demos build --out "$1" --objects "$objects" --episodes 1000 \
        --policy lookahead --observe-stiffness --no-progress
}
corrections_of() {  # STUDENT OUT: the lookahead's corrections on 400 scenes of $objects
    sadem demos build --out "$2" --objects "$objects" --episodes 400 \
        --policy corrections --student "$1" --search-steps 10 \
        --observe-stiffness --seed 5100000 --no-progress
}
case "$set_name" in
    *-imitation|*-imitation-rl)
        objects="${set_name%%-*}"
        run_dir="$runs/low_${objects}_imitation"
        if [ "$set_name" = "$objects-imitation-rl" ] && [ -f "$run_dir/latest.json" ]; then
            exec sadem train low --resume "$run_dir" --objects "$objects" "${rl_flags[@]}"
        fi
        demos="$runs/demos_${objects}_lookahead_stiffness.npz"
        corrections="$runs/demos_${objects}_corrections_student0.npz"
        students=("$runs/imitation_${objects}_0" "$runs/imitation_${objects}_1")
        imitate() {  # OUT PRESET FILE...: a student, unless OUT holds one already
            local out="$1" preset="$2"
            shift 2
            [ -f "$out/checkpoints/model_0.zip" ] || sadem train imitate --out "$out" \
                --preset "$preset" --objects "$objects" --demos "$@" --updates 10000 \
                --eval-every 2500 --no-progress
        }
        stiffness_demos "$demos"
        imitate "${students[0]}" cpu-object-stiffness "$demos"
        corrections_of "${students[0]}/checkpoints/model_0.zip" "$corrections"
        imitate "${students[1]}" cpu-object-stiffness-hint "$demos" "$corrections"
        if [ "$set_name" = "$objects-imitation" ]; then
            echo "${students[1]}/checkpoints/model_0.zip"
            exit 0
        fi
        exec sadem train low --out "$run_dir" --objects "$objects" "${rl_flags[@]}" \
            --preset cpu-object-stiffness-hint "${rl_recipe[@]}" --margin-weight 0.1 \
            --demos "$demos" "$corrections" \
            --init-from "${students[1]}/checkpoints/model_0.zip" --learning-starts 2000
        ;;
esac
case "$set_name" in
    cuboid-stiffness-from-single|train-stiffness-from-single|*-demos|*-lookahead|*-search|*-margin|*-stiffness|*-corrections)
        objects="${set_name%%-*}"
        kind="${set_name#*-}"
        kind="${kind%%-*}"
        extra=()
        more_demos=()
        preset=cpu-object
        if [ "$kind" = search ]; then
            run_dir="$runs/low_${objects}_search"
            demos="$runs/demos_${objects}_search.npz"
            sadem demos build --out "$demos" --objects "$objects" --episodes 1000 \
                --policy lookahead --keep-search --no-progress
            extra=(--search-data)
        elif [ "$kind" = lookahead ] || [ "$kind" = margin ]; then
            run_dir="$runs/low_${objects}_${kind}"
            demos="$runs/demos_${objects}_lookahead.npz"
            sadem demos build --out "$demos" --objects "$objects" --episodes 1000 \
                --policy lookahead --no-progress
            if [ "$kind" = margin ]; then
                extra=(--margin-weight 0.1)
            fi
        elif [ "$kind" = stiffness ] || [ "$kind" = corrections ]; then
            run_dir="$runs/low_${set_name//-/_}"
            demos="$runs/demos_${objects}_lookahead_stiffness.npz"
            stiffness_demos "$demos"
            extra=(--margin-weight 0.1)
            preset=cpu-object-stiffness
            single="$(python -c 'from sadem.agents.checkpoint import shipped_low_level; print(shipped_low_level("single"))')"
            if [ "$set_name" != "$objects-stiffness" ]; then
                extra+=(--init-from "$single" --learning-starts 2000)
            fi
            if [ "$kind" = corrections ]; then
                corrections="$runs/demos_${objects}_corrections.npz"
                corrections_of "$single" "$corrections"
                more_demos=("$corrections")
            fi
        else
            run_dir="$runs/low_${objects}_demos"
            demos="$runs/demos_${objects}.npz"
            sadem demos build --out "$demos" --objects "$objects" --episodes 2000 --no-progress
        fi
        if [ -f "$run_dir/latest.json" ]; then
            exec sadem train low --resume "$run_dir" --objects "$objects" "${rl_flags[@]}"
        fi
        exec sadem train low --out "$run_dir" --objects "$objects" "${rl_flags[@]}" \
            --preset "$preset" "${rl_recipe[@]}" --demos "$demos" "${more_demos[@]}" "${extra[@]}"
        ;;
esac
case "$set_name" in
    single) objects=single; steps=500000; switch=127362 ;;
    cuboid) objects=cuboid; steps=1000000; switch=94193 ;;
    cuboid-from-single) objects=cuboid; steps=1000000; switch=0 ;;
    *) echo "unknown set '$set_name': use single, cuboid, cuboid-from-single or SET-demos / SET-lookahead / SET-search / SET-margin / SET-stiffness (SET: single, cuboid, train) or cuboid-stiffness-from-single / train-stiffness-from-single / SET-corrections / SET-imitation / SET-imitation-rl" >&2; exit 2 ;;
esac
run_dir="$runs/low_${set_name//-/_}"
common=(--preset cpu --objects "$objects" --stiffness mixed --action-type mixed
    --layout fixed --seed 0 --n-envs 1 --checkpoint-every 5000 --eval-every 10000
    --eval-episodes 50)

if [ "$set_name" = cuboid-from-single ] && [ ! -f "$run_dir/latest.json" ]; then
    init="$runs/low_single/checkpoints/model_300000.zip"
    [ -f "$init" ] || { echo "$init missing: train the single set to 300 000 steps first" >&2; exit 2; }
    exec sadem train low "${common[@]}" --out "$run_dir" --learning-rate 3e-4 \
        --learning-starts 2000 --init-from "$init" --total-steps "$steps" \
        --critic-updates-per-step 0.5
fi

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
