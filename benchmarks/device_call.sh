#!/usr/bin/env bash
# One device call: install the carried wheels and this package, run one gpu_rl.sh stage, and pack
# what it writes into $OUT/all.tgz every 15 s as well as at the end. A call cut at the session's
# device budget (rc 124/137) still returns what was in $OUT, so a stage that finished its training
# but not its evaluation still brings back its logs, metrics and exported policies.
#   bash benchmarks/device_call.sh learn_par      # with the stage's variables set, e.g.
#   TASKS=square SEEDS=3 LEARN_SECONDS=70 bash benchmarks/device_call.sh learn_par
# Carry `.whl` without the mujoco-studio wheel (nothing here imports mujoco.studio or its renderer,
# and with its 8.7 MB the tracked tree and the wheels were refused as over the 64 MiB carry in
# session 29),
# and `.whl-ppo` beside it for the ppo stage only: see RESULTS.md's queue.
set -u
back=${OUT:?run this on the device, where OUT is set}
# A warm machine keeps /tmp from the previous call: start clean, or its evaluations refuse to
# overwrite the last call's (session 26) and the pack mixes both calls.
export OUT=/tmp/o; rm -rf "$OUT"; mkdir -p "$OUT"
pack() { (cd /tmp && tar czf "$back/.all.tgz" o 2>/dev/null && mv -f "$back/.all.tgz" "$back/all.tgz"); }
( while sleep 15; do pack; done ) &
packer=$!
t0=$(date +%s)
# No network there: --no-build-isolation, or pip tries to fetch setuptools for the editable install.
python -m pip install -q --no-deps .whl/*.whl $(ls .whl-ppo/*.whl 2>/dev/null) &&
  python -m pip install -q --no-deps --no-build-isolation -e . || exit 3
echo "device_call: installed in $(( $(date +%s) - t0 )) s"
nvidia-smi --query-gpu=name,memory.total --format=csv,noheader
export PYTHONPATH=$PWD
bash benchmarks/gpu_rl.sh "$@" 2>&1 | tee "$OUT/stage.log"
echo "device_call: done in $(( $(date +%s) - t0 )) s"
kill $packer 2>/dev/null
pack
