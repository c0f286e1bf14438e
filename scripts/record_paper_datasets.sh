#!/usr/bin/env bash
# The paper-size random-push datasets (pretrained/README.md, section 1): the stock lerobot-record with the sensor model on (the
# ppg_sim robot's default), in chunks of trials, then one merge per plant.
#   vines:    4 chunks of up to 92 trials of 10 pushes, plant seeds 1000, 2000, 3000, 4000 (+ trial
#             index), and three short ones of up to 30 trials, seeds 5000, 5100, 5200
#   dracaena: 4 chunks of up to 75 trials, plant seeds 6000, 7000, 8000, 9000
# A chunk records for a fixed time (lerobot-record ends episodes by time): on a loaded CPU it ends before
# its last trials, which keep their pushes; the chunks together exceed the paper's 3529 and 2175 pushes.
# A stopped chunk starts again from scratch (its plants are seeded: the same data); finished chunks are
# kept. Chunks may run side by side, one per CPU: name them, e.g. `... vines 1000 2000 & ... vines 3000 4000`.
# The merge into $DATA_ROOT/<plant>_paper runs once every chunk of the plant is recorded.
# Usage: scripts/record_paper_datasets.sh vines|dracaena [chunk seed ...]     (DATA_ROOT, default data)
set -euo pipefail
plant=${1:?usage: $0 vines|dracaena [chunk seed ...]}
shift
root=${DATA_ROOT:-data}
# episodes: 60 s each, about enough for every trial with one recording per CPU (the rest are no-op frames)
case $plant in
  vines) all=(1000 2000 3000 4000 5000 5100 5200); trials=92; episodes=36; fps=2 ;;
  dracaena) all=(6000 7000 8000 9000); trials=75; episodes=9; fps=4 ;;
  *) echo "unknown plant '$plant': give vines or dracaena" >&2; exit 2 ;;
esac
seeds=("${@:-${all[@]}}")
BIN=${BIN:-$(dirname "$0")/../.venv/bin}
for seed in "${seeds[@]}"; do
  chunk=$root/${plant}_$seed
  chunk_trials=$trials chunk_episodes=$episodes
  case $plant/$seed in  # the short chunks that made up the pushes a loaded CPU cut from the others
    vines/5000) chunk_trials=30 chunk_episodes=12 ;;
    vines/5100) chunk_trials=30 chunk_episodes=14 ;;
    vines/5200) chunk_trials=30 chunk_episodes=4 ;;
  esac
  if [[ -f $chunk/meta/.recorded ]]; then echo "$chunk: recorded already"; continue; fi
  rm -rf "$chunk"
  "$BIN"/lerobot-record --robot.type=ppg_sim --robot.sim.plant="$plant" --robot.sim.seed="$seed" \
    --robot.sim.sensor.enabled=true --robot.publish_camera=false --robot.stop_on_sigterm=true \
    --teleop.type=ppg_random_push --teleop.plant="$plant" --teleop.seed="$seed" --teleop.pushes_per_trial=10 \
    --teleop.trials=$chunk_trials --dataset.repo_id="local/${plant}_$seed" --dataset.root="$chunk" \
    --dataset.num_episodes=$chunk_episodes --dataset.fps=$fps --dataset.episode_time_s=60 --dataset.reset_time_s=0 \
    --dataset.single_task="reveal the space behind the leaves" --dataset.push_to_hub=false \
    --dataset.no_stamp=true --play_sounds=false \
    --dataset.depth_encoder.extra_options='{"x265-params": "lossless=1:open-gop=0:bframes=0:log-level=error"}'
  touch "$chunk/meta/.recorded"
done
repo_ids=() roots=()
for seed in "${all[@]}"; do
  [[ -f $root/${plant}_$seed/meta/.recorded ]] || { echo "${plant}_$seed not recorded yet: no merge"; exit 0; }
  repo_ids+=("local/${plant}_$seed") roots+=("$root/${plant}_$seed")
done
join() { local IFS=,; echo "[$*]"; }
rm -rf "${root:?}/${plant}_paper"
"$BIN"/lerobot-edit-dataset --new_repo_id="local/${plant}_paper" --new_root="$root/${plant}_paper" --operation.type=merge \
  --operation.repo_ids="$(join "${repo_ids[@]}")" --operation.roots="$(join "${roots[@]}")"
