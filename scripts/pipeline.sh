#!/usr/bin/env bash
# The whole method on the synthetic benchmark, stage by stage, with one preset:
# benchmark -> encoders -> latents -> pseudo-pairs -> flow (and the oracle's) -> alignment report
# -> per task: co-training latents -> the four policy variants -> rollouts and policy report.
#
#   scripts/pipeline.sh [PRESET] [OUT]      # defaults: default runs/bench
#
# Every stage is one `tactalign` command (printed before it runs); a stage whose
# output exists is skipped, so an interrupted run continues where it stopped.
set -euo pipefail
preset=${1:-default}
out=${2:-runs/bench}
bin=${TACTALIGN:-target/release/tactalign}
if [[ ! -x $bin ]]; then cargo build --release --bin tactalign; fi
lat=$out/latents
tasks=(pivoting insertion lid_closing)

step() { # step OUTPUT COMMAND...: run the command unless OUTPUT exists
  local output=$1; shift
  if [[ -e $output ]]; then echo "== skip (exists: $output)"; return; fi
  echo "== tactalign $*"
  "$bin" "$@"
}

step "$out/manifest.json" synth --preset "$preset" --out "$out"
for e in human robot; do
  step "$out/encoder_$e/checkpoints/last" train-encoder --embodiment $e --data "$out" --preset "$preset" --out "$out/encoder_$e"
  step "$out/report/encoder_$e.json" eval-encoder --encoder "$out/encoder_$e" --dataset "$out/force_$e" --preset "$preset"
  step "$lat/alignment_$e.safetensors" encode --encoder "$out/encoder_$e" --dataset "$out/alignment_$e" --out "$lat/alignment_$e.safetensors"
  for task in "${tasks[@]}"; do
    step "$lat/cotrain_${task}_$e.safetensors" encode --encoder "$out/encoder_$e" --dataset "$out/cotrain_${task}_$e" \
      --out "$lat/cotrain_${task}_$e.safetensors"
  done
done
step "$out/pairs.safetensors" pairs --human "$out/alignment_human" --robot "$out/alignment_robot" --out "$out/pairs.safetensors"
step "$out/flow/checkpoints/last" train-flow --human-latents "$lat/alignment_human.safetensors" \
  --robot-latents "$lat/alignment_robot.safetensors" --pairs "$out/pairs.safetensors" --preset "$preset" --out "$out/flow"
# The ceiling the pseudo-pairs are measured against: the same flow on pairs matched by ground-truth force.
step "$out/pairs_oracle.safetensors" pairs --oracle --human "$out/alignment_human" --robot "$out/alignment_robot" \
  --out "$out/pairs_oracle.safetensors"
step "$out/flow_oracle/checkpoints/last" train-flow --human-latents "$lat/alignment_human.safetensors" \
  --robot-latents "$lat/alignment_robot.safetensors" --pairs "$out/pairs_oracle.safetensors" --preset "$preset" \
  --out "$out/flow_oracle"
step "$out/report/alignment.json" eval-alignment --flow "$out/flow" --human-latents "$lat/alignment_human.safetensors" \
  --robot-latents "$lat/alignment_robot.safetensors" --pairs "$out/pairs.safetensors" --report "$out/report" \
  --robot-force "$out/force_robot" --human-force "$out/force_human" \
  --robot-encoder "$out/encoder_robot" --human-encoder "$out/encoder_human" --probe-preset "$preset" \
  --oracle-flow "$out/flow_oracle"
policies=()
for task in "${tasks[@]}"; do
  step "$lat/cotrain_${task}_human_aligned.safetensors" align --flow "$out/flow" \
    --latents "$lat/cotrain_${task}_human.safetensors" --out "$lat/cotrain_${task}_human_aligned.safetensors"
  robot=(--robot-latents "$lat/cotrain_${task}_robot.safetensors")
  declare -A latents=(
    [robot_only]="${robot[*]}"
    [no_tactile]=""
    [no_alignment]="${robot[*]} --human-latents $lat/cotrain_${task}_human.safetensors"
    [full]="${robot[*]} --human-latents $lat/cotrain_${task}_human_aligned.safetensors"
  )
  for v in robot_only no_tactile no_alignment full; do
    # shellcheck disable=SC2086 # the latents flags are meant to split
    step "$out/policy_${task}_$v/checkpoints/last" train-policy --data "$out" --task "$task" --variant $v \
      ${latents[$v]} --preset "$preset" --out "$out/policy_${task}_$v"
    policies+=(--policy "$out/policy_${task}_$v")
  done
done
echo "== tactalign eval-policy ${policies[*]} --report $out/report --expert"
"$bin" eval-policy "${policies[@]}" --report "$out/report" --expert
