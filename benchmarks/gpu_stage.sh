#!/usr/bin/env bash
# One device call = one stage. Every step has its own timeout so a slow step still leaves the
# others' logs under $OUT. Usage on the device: bash benchmarks/gpu_stage.sh STAGE [STAGE...]
# (the lent machine has no mujoco: the caller installs the carried wheels first, see RESULTS.md).
set -u
OUT=${OUT:-/tmp/out}; mkdir -p "$OUT"
# The device returns at most 8 files, two folders deep: everything a stage writes is packed into
# one archive at exit ($OUT/STAGE[_TASK].tgz), whatever the stage's outcome.
pack() {
  local name=$1${TASK:+_$TASK}
  (cd "$OUT" && tar czf "/tmp/$name.tgz" --exclude='*.tgz' . && find . -mindepth 1 ! -name '*.tgz' -delete \
    && mv "/tmp/$name.tgz" "$OUT/") || echo "packing $OUT failed"
  ls -la "$OUT"
}
trap 'pack "$(IFS=_; echo "$*")"' EXIT
export PYTHONUNBUFFERED=1
# Compiles dominate short calls; the cache lives in the (ignored) repo folder, which a warm
# machine keeps between calls.
export JAX_COMPILATION_CACHE_DIR=$PWD/.jaxcache
export JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS=1
step() {  # step NAME SECONDS CMD...
  local name=$1 secs=$2; shift 2
  echo "=== $name ($(date -u +%H:%M:%S), limit ${secs}s): $*"
  local t0=$SECONDS
  timeout "$secs" "$@" > "$OUT/$name.log" 2>&1
  local rc=$?
  echo "=== $name rc=$rc in $((SECONDS - t0))s"
  grep -v '^Failed to import' "$OUT/$name.log" | tail -n 25
}
# learn_and_eval PREFIX DEFAULT_EXPERIMENT DEFAULT_SECONDS DEFAULT_EVAL_SECONDS BACKEND_FLAGS RUN_FLAGS:
# train guided DMDDPG into runs/PREFIX_<task>_e<experiment>[_TAG], export the actor under $OUT and
# evaluate it on MJX in all four experiments. TASK, EXPERIMENT, TAG, LEARN_SECONDS, EVAL_SECONDS,
# TRIALS, GREEDY, EXTRA (e.g. the hole-pose flags) and RESUME come from the environment.
learn_and_eval() {
  local prefix=$1 exp=${EXPERIMENT:-$2} secs=${LEARN_SECONDS:-$3} eval_secs=${EVAL_SECONDS:-$4}
  local backend_flags=$5 run_flags=$6 task=${TASK:-square} setup
  local name="${prefix}_${task}_e$exp${TAG:+_$TAG}"
  local run="runs/$name" policy="$OUT/${name}_policy"
  # 1/16 of the envs act without noise: metrics.jsonl's greedy_success_rate over time gives the
  # time to solve. A resumed run keeps its stored config: only the time budget (and resumable
  # flags in EXTRA). --max-seconds ends training cleanly after a chunk (with a checkpoint); the
  # timeout is a backstop.
  if [ -n "${RESUME:-}" ]; then setup="--resume"
  else setup="--preset gpu_guided $backend_flags --task $task --experiment $exp $run_flags --greedy-fraction ${GREEDY:-0.0625}"; fi
  step "$name" $((secs + 120)) python train.py $setup --out "$run" --no-progress \
    --max-seconds "$secs" ${EXTRA:-}
  # The run directory holds GiBs of replay; what comes back is the actor, its config and metrics.
  python -m mjx_assembly.eval.export "$run" "$policy"
  step "${name}_eval" "$eval_secs" python eval.py --checkpoint "$policy" --backend mjx \
    --experiment all --trials ${TRIALS:-256} --out "$policy/eval_mjx"
}
for stage in "$@"; do case "$stage" in
  env)
    nvidia-smi --query-gpu=name,memory.total,clocks.sm,clocks.max.sm,power.limit --format=csv > "$OUT/gpu.txt" 2>&1; cat "$OUT/gpu.txt"
    step env_square 300 python benchmarks/env_throughput.py --envs 1024 4096 16384 --task square --steps 10 --json "$OUT/env_square.json"
    if [ -n "${ENV_ROUND:-}" ]; then
      step env_round 200 python benchmarks/env_throughput.py --envs 4096 16384 --task round --steps 10 --json "$OUT/env_round.json"
    fi
    ;;
  expert)
    step expert 540 python eval.py --policy expert --task both --experiment all --trials 1024 --out "$OUT/expert"
    grep -A12 "^Policy" "$OUT/expert/eval.md" 2>/dev/null || grep -A12 "^Policy" "$OUT/expert.log"
    ;;
  train)
    # The gpu preset (paper's observations and rewards) on MJX contact physics; TP_GUIDED=1 adds the
    # guided preset's row.
    step train_tp 200 python benchmarks/train_throughput.py --num-envs ${TP_ENVS:-1024 4096} --json "$OUT/train_tp.json"
    # (An `if`, not `[ ] &&`: a false test as the last command made the stage exit 1.)
    if [ -n "${TP_GUIDED:-}" ]; then
      step train_tp_guided 150 python benchmarks/train_throughput.py --preset gpu_guided \
        --num-envs 4096 --json "$OUT/train_tp_guided.json"
    fi
    ;;
  scaling)
    step scaling 260 python benchmarks/scaling.py --json "$OUT/scaling.json"
    ;;
  learn)
    # Guided DMDDPG on MJX contact physics; the defaults are the fixed square hole.
    learn_and_eval gpu_mjx 1 360 180 "" "--checkpoint-every 5"
    ;;
  learn_kin)
    # Train on the kinematic toy (rigid walls, no dynamics: far more updates per second) with the
    # hole pose randomized, then test on MJX contact physics in all four experiments (Table 6).
    # A toy-trained actor transferred to MJX on the CPU (benchmarks/LEVERS_CPU.md, run H).
    learn_and_eval gpu_kin 4 300 240 "--backend kinematic" \
      "--checkpoint-every 20 --total-episodes ${EPISODES:-2000000}"
    ;;
  compare)
    # The three algorithms on one wall-clock budget (CMP_SECONDS each, after its compile), SEEDS
    # learners each side by side, guided preset on the kinematic toy; TASK, EXPERIMENT, GREEDY, SEED (the
    # first seed), TAG and EXTRA as in learn. The actors come back for evaluation.
    for a in ${ALGOS:-dmddpg maddpg ddpg}; do
      name="kin_$a${TAG:+_$TAG}"
      step "$name" $((${CMP_SECONDS:-75} + 120)) python train.py --preset gpu_guided --backend kinematic \
        --task ${TASK:-square} --experiment ${EXPERIMENT:-1} --algo "$a" --seed ${SEED:-0} \
        --num-seeds ${SEEDS:-3} --greedy-fraction ${GREEDY:-0.0625} --max-seconds ${CMP_SECONDS:-75} \
        --out "runs/$name" --no-progress ${EXTRA:-}
      python -m mjx_assembly.eval.export "runs/$name" "$OUT/${name}_policy"
    done
    ;;
  unguided)
    # The paper's setting (no expert envs, no BC; observations, actions and rewards of the gpu
    # preset) at GPU scale on the kinematic toy: does anything learn?
    step gpu_unguided $((${LEARN_SECONDS:-240} + 120)) python train.py --preset gpu --backend kinematic \
      --task square --greedy-fraction 0.0625 --max-seconds ${LEARN_SECONDS:-240} --out runs/gpu_unguided \
      --no-progress ${EXTRA:-}
    python -m mjx_assembly.eval.export runs/gpu_unguided "$OUT/gpu_unguided_policy"
    ;;
  *) echo "unknown stage $stage"; exit 2 ;;
esac; done
