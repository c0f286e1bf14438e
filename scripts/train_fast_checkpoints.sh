#!/usr/bin/env bash
# The fast checkpoints (pretrained/README.md, section 7): SRPNets at half the standard widths (8..64,
# action branch 64), which plan about 3x faster in float32, for CPUs without native bfloat16, where
# ppg-benchmark's --networks=auto picks them. Trains one per plant on the paper-size datasets, the two side
# by side on one torch thread each (2000 steps of 32, validated every 200, kept at the best val AP, the
# planner's threshold F1-best on val), then installs each as pretrained/<plant>_fast with the planner
# settings chosen on validation seeds for the plant's standard checkpoint (the Dracaena's revisit discount),
# then those chosen on validation seeds for the fast one itself (sections 8 and 13: the calibration of its
# predictions, the Dracaena's scoring).
# A plant whose run finished before (its results.json) is only installed again.
# Usage: scripts/train_fast_checkpoints.sh [vines|dracaena ...]   (default both; DATA_ROOT and OUT_ROOT as in
#   train_paper_models.sh)
set -euo pipefail
root=${DATA_ROOT:-${HF_LEROBOT_HOME:-$HOME/.cache/huggingface/lerobot}/ppg_lerobot}
out=${OUT_ROOT:-outputs/fast}
here=$(dirname "$0")
BIN=${BIN:-$here/../.venv/bin}
pretrained=$here/../policies/lerobot_policy_srpnet/pretrained
train() {  # plant dataset preset planner_batch_size chosen_settings_json
  local run=$out/$1
  if [[ ! -f $run/results.json ]]; then
    mkdir -p "$run"
    "$BIN"/ppg-srpnet-ablation --dataset.root="$root/$2" --dataset.repo_id="ppg_lerobot/$2" --output_dir="$run" \
      --variants='[full]' --model.preset="$3" --model.widths='[8,8,16,32,64]' --model.action_channels=64 \
      --train.steps=2000 --train.batch_size=32 --train.eval_every=200 --train.seed=0 --threads=1 >"$run.log" 2>&1
  fi
  "$BIN"/python - "$run" "$pretrained/$1" "$pretrained/${1%_fast}" "$4" "$5" <<'EOF'
import json, shutil, sys
from pathlib import Path

run, installed, standard = map(Path, sys.argv[1:4])
shutil.rmtree(installed, ignore_errors=True)
shutil.copytree(run / "full", installed)
ap = json.loads((installed / "ap.json").read_text())
ap |= {"best_step": json.loads((run / "results.json").read_text())["results"]["full"]["best_step"],
       "run": "scripts/train_fast_checkpoints.sh"}
(installed / "ap.json").write_text(json.dumps(ap, indent=2) + "\n")
config = json.loads((installed / "config.json").read_text())
planning = ("revisit_discount", "revisit_radius_m", "planner", "scoring", "cem_iterations", "cem_samples",
            "cem_elite_fraction", "planner_seed", "planner_batch_size")
config |= {key: value for key, value in json.loads((standard / "config.json").read_text()).items() if key in planning}
config["planner_batch_size"] = int(sys.argv[4])
config |= json.loads(sys.argv[5])
(installed / "config.json").write_text(json.dumps(config, indent=4) + "\n")
print(f"{installed}: installed from {run}")
EOF
}
declare -A dataset=([vines]=vines_paper_vines_all [dracaena]=dracaena_paper_dracaena)
declare -A preset=([vines]=cpu_200px [dracaena]=cpu)  # the standard checkpoint's resolution
# pushes per decoder pass, the fastest in float32 on a 2-core AVX2 EPYC (scores identical at any batch):
# the Dracaena's 100 px passes are small enough that 128 beats 32 by about 8 %, the vines' 200 px ones not
declare -A planner_batch=([vines]=32 [dracaena]=128)
# chosen for the fast checkpoints on validation seeds 80000-80039 (pretrained/README.md, sections 8 and 13):
# the calibration of their predictions, and the Dracaena's scoring by expected new area
declare -A chosen=([vines]='{"predicted_area_scale": 0.79}' [dracaena]='{"scoring": "expected", "predicted_area_scale": 0.94}')
plants=("$@")
[[ ${#plants[@]} -gt 0 ]] || plants=(vines dracaena)
pids=()
for plant in "${plants[@]}"; do
  [[ -v dataset[$plant] ]] || { echo "unknown plant '$plant': give vines or dracaena" >&2; exit 2; }
  train "${plant}_fast" "${dataset[$plant]}" "${preset[$plant]}" "${planner_batch[$plant]}" "${chosen[$plant]}" &
  pids+=($!)
done
for pid in "${pids[@]}"; do wait "$pid"; done
