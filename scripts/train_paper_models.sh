#!/usr/bin/env bash
# Table 1 on the paper-size datasets (pretrained/README.md, section 2): one ppg-srpnet-ablation run per label rule, network size,
# training seed and group of variants; 2000 steps of 32 (22 epochs of the vines' 2903 train pushes, 28 of
# the Dracaena's 2280), validated every 200, each variant kept at its best val AP.
#   groups: main = full, no_image, no_action (the rows with 3 seeds); rest = no_height, no_rgb, no_flip,
#           no_jitter (one seed); full = full alone (the network sizes compared)
# A run whose results.json exists is skipped (a stopped one starts again; training is seeded). Each run's
# results.json is copied to policies/lerobot_policy_srpnet/pretrained/table1/, which scripts/ablation_table.py
# reads by default (the committed Table 1).
# Usage: scripts/train_paper_models.sh vines_all|vines_5cm|dracaena cpu|cpu_200px seed [main|rest|full]
#   DATA_ROOT (default $HF_LEROBOT_HOME/ppg_lerobot, where ppg-regenerate-datasets puts them) holds the
#   labelled datasets, OUT_ROOT (default
#   outputs/paper) the runs; THREADS (default 1): two runs side by side on a 2-core CPU.
set -euo pipefail
rule=${1:?usage: $0 vines_all|vines_5cm|dracaena cpu|cpu_200px seed [main|rest|full]}
preset=${2:?give the network size: cpu or cpu_200px}
seed=${3:?give the training seed}
group=${4:-main}
case $rule in
  vines_all|vines_5cm) dataset=vines_paper_$rule ;;
  dracaena) dataset=dracaena_paper_dracaena ;;
  *) echo "unknown rule '$rule': give vines_all, vines_5cm or dracaena" >&2; exit 2 ;;
esac
case $group in
  main) variants="[full, no_image, no_action]" suffix= ;;
  rest) variants="[no_height, no_rgb, no_flip, no_jitter]" suffix=_rest ;;
  full) variants="[full]" suffix=_full ;;
  *) echo "unknown group '$group': give main, rest or full" >&2; exit 2 ;;
esac
root=${DATA_ROOT:-${HF_LEROBOT_HOME:-$HOME/.cache/huggingface/lerobot}/ppg_lerobot}
out=${OUT_ROOT:-outputs/paper}/${rule}_${preset}_seed$seed$suffix
if [[ -f $out/results.json ]]; then echo "$out: trained already"; exit 0; fi
BIN=${BIN:-$(dirname "$0")/../.venv/bin}
mkdir -p "$out"
"$BIN"/ppg-srpnet-ablation --dataset.root="$root/$dataset" --dataset.repo_id="ppg_lerobot/$dataset" --output_dir="$out" \
  --variants="$variants" --model.preset="$preset" --train.steps=2000 --train.batch_size=32 \
  --train.eval_every=200 --train.seed="$seed" --threads="${THREADS:-1}" 2>&1 | tee "$out.log"
cp "$out/results.json" "$(dirname "$0")/../policies/lerobot_policy_srpnet/pretrained/table1/$(basename "$out").json"
