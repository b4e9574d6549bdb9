#!/usr/bin/env bash
# GPU check: the CUDA tests, then the bench on the GPU (core vs floor sweeping B up to 16,384 at N = 16,
# the core options, the recurrent trainer; each with the eager and the compiled sidelobe kernel), written as
# JSON and markdown. Sized to finish in under 5 minutes on one GPU (not yet run on one).
#
#   scripts/gpu_check.sh                    # on a CUDA machine: results in out/gpu_check/
#   scripts/gpu_check.sh --device cpu       # dry run here: the same steps at small B, no CUDA tests
#   scripts/gpu_check.sh --out DIR          # write somewhere else
set -euo pipefail
cd "$(dirname "$0")/.."

device=cuda
out=out/gpu_check
while [ $# -gt 0 ]; do
  case "$1" in
    --device) device="$2"; shift 2 ;;
    --out) out="$2"; shift 2 ;;
    *) echo "gpu_check.sh: unknown argument '$1'; allowed: --device cuda|cpu, --out DIR" >&2; exit 2 ;;
  esac
done
mkdir -p "$out"
export PYTHONUNBUFFERED=1

case "$device" in
  cuda*)
    python - <<PY || { echo "gpu_check.sh: torch sees no CUDA device; run with --device cpu for the dry run" >&2; exit 1; }
import torch, sys
sys.exit(0 if torch.cuda.is_available() else 1)
PY
    nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv > "$out/gpu.txt" 2>&1 || true
    python -c "import torch; print('torch', torch.__version__, 'cuda', torch.version.cuda, torch.cuda.get_device_name(0))" \
      | tee -a "$out/gpu.txt"
    # every test that touches CUDA (skipped on a CPU-only machine, so run here on the GPU)
    tests_rc=0
    python -m pytest -q -rs tests -k "cuda" 2>&1 | tee "$out/cuda_tests.txt" || tests_rc=$?
    bs=64,256,1024,4096,16384
    repeats=5
    min_time=0.2
    threads=4
    trainer_sets=()
    ;;
  cpu)
    tests_rc=0
    bs=2,4
    repeats=2
    min_time=0.0
    threads=1
    trainer_sets=(--trainer-set train.num_envs=2 --trainer-set train.rollout_steps=10 --trainer-set train.bptt_chunk=5
                  --trainer-set train.epochs=1 --trainer-set env.max_cycles=10)
    echo "dry run on CPU: CUDA tests skipped" > "$out/cuda_tests.txt"
    ;;
  *) echo "gpu_check.sh: --device must be cuda, cuda:K or cpu, got '$device'" >&2; exit 2 ;;
esac

python -m marl_vaa.bench --device "$device" --threads "$threads" --sections core,variants,trainer --ns 16 --bs "$bs" \
  --repeats "$repeats" --min-time "$min_time" --trainer-configs configs/mappo-paper-16.yaml,configs/ppo_la-paper-16.yaml \
  "${trainer_sets[@]}" --json "$out/bench_${device%%:*}.json" --markdown "$out/bench_${device%%:*}.md"
echo "gpu_check.sh: wrote $out/bench_${device%%:*}.json, $out/bench_${device%%:*}.md, $out/cuda_tests.txt"
if [ "$tests_rc" != 0 ]; then echo "gpu_check.sh: CUDA tests failed (see $out/cuda_tests.txt)" >&2; exit "$tests_rc"; fi
