#!/usr/bin/env bash
# Reward-only (issue 14) device stages. Usage on the device, after installing the carried wheels
# (`python -m pip install --no-deps .whl/*.whl; python -m pip install --no-deps --no-build-isolation -e .`):
#   bash benchmarks/gpu_rl.sh sweep   VARIANT...   # variants of gpu_rl on the toy, side by side
#   bash benchmarks/gpu_rl.sh learn              # train.py --preset gpu_rl, export, eval on MJX
#   bash benchmarks/gpu_rl.sh learn_par          # the same, one train.py process per task and seed
#   bash benchmarks/gpu_rl.sh default            # `python train.py` with no flags (issue 14 goal 8)
#   bash benchmarks/gpu_rl.sh anywhere           # issue 18 item 7: the hole anywhere, critic layer
#                                                # norm, actor snapshots; the step chosen on the toy's
#                                                # eval-seed-8 poses, evaluated on MJX on seed 7's
#   bash benchmarks/gpu_rl.sh uncertain          # issue 18 item 5: gpu_rl on MJX with the hole pose
#                                                # error, the wrench observed and F/T noise; the
#                                                # robustness grid beside the expert and the search
#                                                # (RESUME=1: continue the last call's run)
#   bash benchmarks/gpu_rl.sh ppo                # brax's PPO on the gpu_rl env (benchmarks/brax_ppo.py),
#                                                # one process per task and seed; needs the ppo extra
#                                                # (wheels: brax, jaxopt, ml_collections, pyyaml)
#   bash benchmarks/gpu_rl.sh ppo_rate           # issue 14 goal 7's rates: one PPO training epoch on
#                                                # MJX (brax's training/sps) beside the env alone,
#                                                # at each of ENVS (default "4096 16384"), one at a time
# SECONDS_EACH, CHUNKS, BACKEND, TASK, TASKS, SEEDS, SEED_LIST, LEARN_SECONDS, TRIALS, EXTRA, VARIANT come from the
# environment; MEM_TOTAL (default 0.9) is the share of GPU memory the sweep's processes split, so that
# a learn stage can run beside a sweep with XLA_PYTHON_CLIENT_MEM_FRACTION set to the rest.
set -u
OUT=${OUT:-/tmp/out}; mkdir -p "$OUT"
export PYTHONUNBUFFERED=1 JAX_COMPILATION_CACHE_DIR=$PWD/.jaxcache JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS=1
stage=$1; shift
# The per-process stages run one process per "TASK:SEED" of TASKS x 0..SEEDS-1 (or x SEED_LIST, e.g.
# "1 2"; defaults given per stage), each with an equal share `frac` of MEM_TOTAL of the GPU memory.
task_seed_jobs() {  # DEFAULT_TASKS DEFAULT_SEEDS
  jobs=(); for task in ${TASKS:-$1}; do
    for s in ${SEED_LIST:-$(seq 0 $(( ${SEEDS:-$2} - 1 )))}; do jobs+=("$task:$s"); done
  done
  frac=$(python -c "print(round(${MEM_TOTAL:-0.9} / ${#jobs[@]}, 3))")
}
split_job() { task=${1%%:*}; s=${1##*:}; }  # "TASK:SEED" -> task, s
# An export compiles a little on the GPU; without a memory fraction each of the parallel ones
# claims 75% of it and all but the first die of CUDA_ERROR_OUT_OF_MEMORY (session 26, learn_par).
export_actor() { XLA_PYTHON_CLIENT_MEM_FRACTION=${EXPORT_MEM_FRACTION:-0.05} python -m mjx_assembly.eval.export "$@"; }
# RUN DEST [snapshots]: what comes back of a run directory: its config and metrics, and with
# "snapshots" the latest SNAPSHOTS_BACK (default 8) of the actors train.py --snapshot-every kept
# (about 0.6 MB each; the slow average's and, in snapshots_online, the online actor's), to choose
# one on a CPU. All of them would not: a run resumed over three calls had 34, and all.tgz comes
# back only under 16 MiB (session 40).
return_run() {
  mkdir -p "$2"; cp "$1/config.json" "$1/metrics.jsonl" "$2/"
  [ "${3:-}" = snapshots ] || return 0
  local kind snap step
  for kind in snapshots snapshots_online; do
    snap=$1/$kind; [ -d "$snap/checkpoints" ] || continue
    # Afresh each time: the stage's mirror calls this every 15 s, and older copies would add up.
    rm -rf "$2/$kind"; mkdir -p "$2/$kind/checkpoints"; cp "$snap/config.json" "$2/$kind/"
    for step in $(ls "$snap/checkpoints" | sort -n | tail -n ${SNAPSHOTS_BACK:-8}); do
      cp -r "$snap/checkpoints/$step" "$2/$kind/checkpoints/"
    done
  done
}
case "$stage" in
  sweep)
    # One process per variant on the one GPU: the toy's small kernels leave it mostly idle, so
    # side by side costs each variant little. Each process takes a slice of the GPU memory.
    n=$#; frac=$(python -c "print(round(${MEM_TOTAL:-0.9} / $n, 3))")
    i=0
    for v in "$@"; do
      XLA_PYTHON_CLIENT_MEM_FRACTION=$frac timeout $(( ${SECONDS_EACH:-120} + 240 )) \
        python benchmarks/rl_sweep.py --preset gpu_rl --chunks ${CHUNKS:-100000} \
        --seconds ${SECONDS_EACH:-120} --out "$OUT/sweep" \
        --variant "$v,backend=\"${BACKEND:-kinematic}\"" > "$OUT/sweep_$i.log" 2>&1 &
      i=$((i + 1))
    done
    wait
    grep -h "rl_sweep:" "$OUT"/sweep_[0-9]*.log; grep -h -i "error\|Traceback" "$OUT"/sweep_[0-9]*.log | head
    python benchmarks/rl_sweep.py --best --out "$OUT/sweep" | tee "$OUT/best_variant.txt" /tmp/best_variant.txt
    # One run directory per variant: packed, since at most 8 files come back from the device.
    (cd "$OUT" && tar czf sweep.tgz sweep && rm -rf sweep)
    ;;
  learn)
    # --overwrite: a warm machine keeps the run directory of an earlier call of this stage.
    task=${TASK:-square}; run=runs/rl_${task}_${BACKEND:-kinematic}
    # VARIANT: a sweep variant (NAME:FIELD=VALUE,...) trained with train.py; "best": the last sweep's.
    variant=${VARIANT:-}; [ "$variant" = best ] && variant=$(cat /tmp/best_variant.txt)
    if [ -n "$variant" ]; then
      EXTRA="${EXTRA:-} $(python benchmarks/rl_sweep.py --flags "${variant%%,backend=*}")"
      echo "variant: $variant"
    fi
    timeout $(( ${LEARN_SECONDS:-240} + 200 )) python train.py --preset gpu_rl --backend ${BACKEND:-kinematic} \
      --task "$task" --num-seeds ${SEEDS:-3} --out "$run" --overwrite --no-progress --max-seconds ${LEARN_SECONDS:-240} \
      ${EXTRA:-} > "$OUT/learn_$task.log" 2>&1
    echo "learn rc=$?"; grep -v "^Failed to import" "$OUT/learn_$task.log" | tail -n 4
    export_actor "$run" "$OUT/rl_${task}_policy"
    return_run "$run" "$OUT/learn_run"
    # The seeds' evals side by side: each compiles its own MJX rollout, mostly on the host's CPUs.
    for s in $(seq 0 $(( ${SEEDS:-3} - 1 ))); do
      XLA_PYTHON_CLIENT_MEM_FRACTION=${EVAL_MEM_FRACTION:-0.25} timeout 300 python eval.py \
        --checkpoint "$OUT/rl_${task}_policy" --seed-index $s --backend mjx --experiment all \
        --trials ${TRIALS:-256} --out "$OUT/rl_${task}_policy/eval_mjx_s$s" > "$OUT/eval_${task}_s$s.log" 2>&1 &
    done
    wait
    for s in $(seq 0 $(( ${SEEDS:-3} - 1 ))); do
      echo "eval seed $s"; grep -v "^Failed to import" "$OUT/eval_${task}_s$s.log" | tail -n 12
    done
    (cd "$OUT" && tar czf "rl_${task}.tgz" "rl_${task}_policy" && rm -rf "rl_${task}_policy")
    ;;
  learn_par)
    # One train.py process per (task, seed), side by side on the one GPU: in session 14 three
    # single-seed processes each ran ~4x the chunks per second of one process of three vmapped
    # seeds at 4,096 envs (RESULTS.md), so seeds are processes here, not a vmap axis. That holds for
    # the toy only: on MJX one process fills the GPU, and two side by side ran at half the rate each
    # and compiled in 193 s against 76 s (session 27), so give BACKEND=mjx one task and seed per call.
    backend=${BACKEND:-kinematic}; task_seed_jobs "square round" 3
    job() { split_job "$1"; run=runs/rl_${task}_${backend}_s$s; }
    for j in "${jobs[@]}"; do
      job "$j"
      XLA_PYTHON_CLIENT_MEM_FRACTION=$frac timeout $(( ${LEARN_SECONDS:-240} + 200 )) python train.py \
        --preset gpu_rl --backend $backend --task $task --seed $s --out "$run" \
        --overwrite --no-progress --max-seconds ${LEARN_SECONDS:-240} ${EXTRA:-} \
        > "$OUT/learn_${task}_s$s.log" 2>&1 &
    done
    wait
    mkdir -p "$OUT/runs"
    for j in "${jobs[@]}"; do
      job "$j"
      echo "learn $task seed $s:"; grep -v "^Failed to import" "$OUT/learn_${task}_s$s.log" | tail -n 3
      # With --snapshot-every N: benchmarks/checkpoint_sweep.py RUN/snapshots --seed 8 --choose.
      return_run "$run" "$OUT/runs/run_${task}_s$s" snapshots
      export_actor "$run" "$OUT/runs/policy_${task}_s$s" > /dev/null &
    done
    wait
    # TRIALS=0: no eval here. The exports come back and eval.py runs on MJX on a CPU instead
    # (256 trials: 22-44 s per experiment for the square hole on the 2-core dev machine, 130-240 s
    # for the round one; session 27), which leaves the device's time to training.
    [ "${TRIALS:-256}" = 0 ] && { echo "learn_par: TRIALS=0, no eval"; exit 0; }
    # Each eval compiles its own MJX rollout, mostly on the host's CPUs.
    for j in "${jobs[@]}"; do
      job "$j"
      XLA_PYTHON_CLIENT_MEM_FRACTION=${EVAL_MEM_FRACTION:-0.1} timeout ${EVAL_SECONDS:-240} python eval.py \
        --checkpoint "$OUT/runs/policy_${task}_s$s" --backend mjx --experiment all \
        --trials ${TRIALS:-256} --out "$OUT/runs/policy_${task}_s$s/eval_mjx" > "$OUT/eval_${task}_s$s.log" 2>&1 &
    done
    wait
    for j in "${jobs[@]}"; do
      job "$j"
      echo "eval $task seed $s"; grep -v "^Failed to import" "$OUT/eval_${task}_s$s.log" | grep "succeeded\|rror"
    done
    ;;
  default)
    # Issue 14 goal 8: `python train.py` with no flag but its run directory, as a new user runs it
    # on a GPU box (the `gpu_rl` preset on MJX, a first-run budget of 300,000 episodes); then its
    # export, evaluated on MJX on the CPU afterwards (or here with TRIALS > 0). A fresh folder: a
    # warm machine keeps runs/ from the previous call. EXTRA="--task round --seed 1" gives the other
    # holes and seeds of that default for goal 2 (one budget for every seed).
    run=runs/default_$(date +%s)
    timeout ${LEARN_TIMEOUT:-540} python train.py --out $run --no-progress ${EXTRA:-} > "$OUT/default.log" 2>&1
    echo "default rc=$?"; grep -v "^Failed to import" "$OUT/default.log" | grep "train.py: " | tail -n 6
    return_run $run "$OUT/runs/default" snapshots  # EXTRA="--snapshot-every N"
    export_actor $run "$OUT/runs/default_policy" > /dev/null
    if [ "${TRIALS:-0}" != 0 ]; then
      XLA_PYTHON_CLIENT_MEM_FRACTION=${EVAL_MEM_FRACTION:-0.25} timeout ${EVAL_SECONDS:-240} python eval.py \
        --checkpoint "$OUT/runs/default_policy" --backend mjx --experiment all --trials $TRIALS \
        --out "$OUT/runs/default_policy/eval_mjx" 2>&1 | grep "succeeded\|rror"
    fi
    ;;
  anywhere)
    # The whole pose set (experiment 5), one train.py per task and seed. The checkpoint is chosen
    # on poses of eval seed 8 and reported on those of seed 7, both drawn independently of
    # training; snapshots (kilobytes each) stand in for the 1.25 GB checkpoints.
    # The square hole trains past the evaluated tilts (20 ± 35°, up to 55°, against 47.5°): on the
    # CPU its edge tilts were its failures, and the wider range lifted them; the round hole's two
    # seeds did no better with it (LEVERS_CPU.md, session 22). TRAIN_TILT_RANGE sets the square's.
    train_range() { [ "$1" = square ] && echo "--env hole_tilt_range=${TRAIN_TILT_RANGE:-0.61086524}"; }
    sym() { [ "$1" = round ] && echo true || echo false; }
    task_seed_jobs "square round" 1
    for j in "${jobs[@]}"; do
      split_job "$j"; run=runs/any_${task}_s$s
      XLA_PYTHON_CLIENT_MEM_FRACTION=$frac timeout $(( ${LEARN_SECONDS:-240} + 200 )) python train.py \
        --preset gpu_rl --backend ${BACKEND:-kinematic} --task $task --seed $s --out $run --overwrite --no-progress \
        --max-seconds ${LEARN_SECONDS:-240} --critic-layer-norm true --snapshot-every ${SNAPSHOT_EVERY:-5} \
        --checkpoint-every 100000 --env symmetric_orientation=$(sym $task) --env round_yaw_invariant=true \
        --experiment 5 $(train_range $task) ${EXTRA:-} > "$OUT/any_${task}_s$s.log" 2>&1 &
    done
    wait
    mkdir -p "$OUT/runs"
    for j in "${jobs[@]}"; do
      split_job "$j"; run=runs/any_${task}_s$s
      echo "anywhere $task seed $s:"; grep -v "^Failed to import" "$OUT/any_${task}_s$s.log" | tail -n 3
      return_run "$run" "$OUT/runs/any_${task}_s$s"
      XLA_PYTHON_CLIENT_MEM_FRACTION=${EVAL_MEM_FRACTION:-0.1} python benchmarks/checkpoint_sweep.py \
        $run/snapshots --trials ${TRIALS:-256} --seed 8 --choose --experiment 5 \
        > "$OUT/runs/any_${task}_s$s/sweep_seed8.jsonl" 2> "$OUT/sweep_${task}_s$s.err" &
    done
    wait
    for j in "${jobs[@]}"; do
      split_job "$j"; run=runs/any_${task}_s$s; d=$OUT/runs/any_${task}_s$s
      step=$(python -c "import json,sys; print(json.loads(open(sys.argv[1]).readlines()[-1])['chosen'])" \
             $d/sweep_seed8.jsonl) || { echo "no sweep for $task seed $s"; continue; }
      export_actor $run/snapshots $d/policy --step $step > /dev/null
      XLA_PYTHON_CLIENT_MEM_FRACTION=${EVAL_MEM_FRACTION:-0.1} timeout ${EVAL_SECONDS:-240} python eval.py \
        --checkpoint $d/policy --backend mjx --experiment 5 --seed 7 --trials ${TRIALS:-256} \
        --out $d/policy/eval_mjx_seed7 > "$OUT/eval_any_${task}_s$s.log" 2>&1 &
    done
    wait
    for j in "${jobs[@]}"; do
      split_job "$j"
      echo "anywhere $task seed $s, chosen $(tail -n 1 $OUT/runs/any_${task}_s$s/sweep_seed8.jsonl), MJX on seed 7:"
      grep -v "^Failed to import" "$OUT/eval_any_${task}_s$s.log" | grep "succeeded\|rror"
    done
    ;;
  uncertain)
    # Issue 18 item 5. gpu_rl on MJX contact physics (the toy has no wrench) with the hole's pose
    # error drawn per episode (uniform within ±1 mm and ±1°), the wrench and its last 4 readings
    # in the observation, F/T noise of 1 N, the admittance mode at friction 0.3: the setting in
    # which the search copes with each error alone (RESULTS.md, session 24). One train.py per
    # task and seed; then one eval.py per run: the robustness grid (GRID: cross or full) of the
    # learned actor, the expert and the search with its tilt follower, side by side, same env
    # and noise.
    env_flags="--env admittance=true --env contact_friction=0.3"
    # LATERAL_ERROR (m) and TILT_ERROR (rad) widen the drawn error: EXTRA cannot, since train.py
    # refuses a field given twice.
    learn_flags="$env_flags --env hole_lateral_error=${LATERAL_ERROR:-0.001} --env hole_tilt_error=${TILT_ERROR:-0.01745}
      --env pose_error_distribution=uniform --env obs_wrench=true --env obs_wrench_history=4
      --env ft_noise_force=1.0"
    search_flags="--search follow_wall=0.2 --search follow_depth=0.02 --search slow_bore_depth=0.002
      --search slow_bore_speed=0.0001 --search touch_speed=0.00005"
    task_seed_jobs square 1; pids=()
    for j in "${jobs[@]}"; do
      split_job "$j"; run=runs/unc_${task}_s$s
      if [ "${RESUME:-0}" = 1 ]; then
        # Continue the run a previous call left on this warm machine (runs/ and the persistent
        # compilation cache stay between calls; the cache has saved little or most of the
        # compile: 61 s against 65 s in session 40, 20 s against 64 s in session 41): the stored
        # config, LEARN_SECONDS more of training, the same mirror, export and grid.
        [ -f $run/config.json ] || { echo "uncertain: RESUME=1 but no $run on this machine"; exit 4; }
        train_args="--out $run --resume"
      else
        train_args="--preset gpu_rl --backend mjx --task $task --seed $s --out $run --overwrite
          --checkpoint-every 100000 --snapshot-every ${SNAPSHOT_EVERY:-10} $learn_flags ${EXTRA:-}"
      fi
      XLA_PYTHON_CLIENT_MEM_FRACTION=$frac timeout $(( ${LEARN_SECONDS:-240} + 200 )) python train.py \
        $train_args --no-progress --max-seconds ${LEARN_SECONDS:-240} > "$OUT/unc_${task}_s$s.log" 2>&1 &
      pids+=($!)
    done
    # A call cut before the stage copies the run out (an H100 compiles this chunk in ~150 s)
    # still brings back the metrics and the snapshot actors so far.
    ( while sleep 15; do for j in "${jobs[@]}"; do split_job "$j"
        return_run runs/unc_${task}_s$s "$OUT/runs/unc_${task}_s$s" snapshots 2>/dev/null; done; done ) &
    mirror=$!
    wait "${pids[@]}"
    kill $mirror
    mkdir -p "$OUT/runs"
    for j in "${jobs[@]}"; do
      split_job "$j"; run=runs/unc_${task}_s$s; d=$OUT/runs/unc_${task}_s$s
      echo "uncertain $task seed $s:"; grep -v "^Failed to import" "$OUT/unc_${task}_s$s.log" | tail -n 3
      return_run $run $d
      export_actor $run $d/policy > /dev/null &&
        XLA_PYTHON_CLIENT_MEM_FRACTION=${EVAL_MEM_FRACTION:-0.1} timeout ${EVAL_SECONDS:-240} python eval.py \
        --checkpoint $d/policy --policy checkpoint expert search --backend mjx \
        --robustness ${GRID:-cross} --trials ${TRIALS:-64} --max-steps ${MAX_STEPS:-1500} \
        --env ft_noise_force=1.0 $search_flags --out $d/policy/robust_mjx > "$OUT/robust_${task}_s$s.log" 2>&1 &
    done
    wait
    for j in "${jobs[@]}"; do
      split_job "$j"
      echo "robustness $task seed $s:"; grep -v "^Failed to import" "$OUT/robust_${task}_s$s.log" | tail -n 30
    done
    ;;
  ppo)
    # The peer of issue 14 goal 7: PPO on the same env, reward only, its last policy on MJX.
    task_seed_jobs square 1
    for j in "${jobs[@]}"; do
      split_job "$j"
      XLA_PYTHON_CLIENT_MEM_FRACTION=$frac timeout $(( ${LEARN_SECONDS:-240} + ${EVAL_SECONDS:-200} )) \
        python benchmarks/brax_ppo.py --preset gpu_rl --backend ${BACKEND:-kinematic} --task $task \
        --seed $s --seconds ${LEARN_SECONDS:-240} --num-envs ${NUM_ENVS:-4096} --trials ${TRIALS:-256} \
        --out "$OUT/ppo_${task}_s$s" ${EXTRA:-} > "$OUT/ppo_${task}_s$s.log" 2>&1 &
    done
    wait
    for j in "${jobs[@]}"; do
      split_job "$j"
      echo "ppo $task seed $s:"; grep -h "brax_ppo:\|rror" "$OUT/ppo_${task}_s$s.log" | tail -n 14
    done
    ;;
  ppo_rate)
    # Alone on the GPU, one after the other: two processes side by side would share its rate.
    # Three epochs of 2 M env steps (--max-steps 6e6): brax times its first epoch with the compile
    # inside, so the rate is the later epochs' training/sps, not the first's.
    for n in ${ENVS:-4096 16384}; do
      timeout ${RATE_TIMEOUT:-240} python benchmarks/brax_ppo.py --preset gpu_rl --backend mjx \
        --task ${TASK:-square} --seconds 1e9 --max-steps ${RATE_STEPS:-6e6} --num-envs $n --trials 0 --out "$OUT/ppo_rate_$n" \
        > "$OUT/ppo_rate_$n.log" 2>&1
      grep -h "brax_ppo:\|rror" "$OUT/ppo_rate_$n.log" | tail -n 4
      grep -h '"training/sps"' "$OUT/ppo_rate_$n/progress.jsonl" | python -c \
        "import json,sys; r = [json.loads(l) for l in sys.stdin]; [print('ppo $n envs: epoch', i + 1, 'training/sps', round(x['training/sps']), 'at', x['wall_s'], 's') for i, x in enumerate(y for y in r if y['kind'] == 'eval')]"
      timeout ${RATE_TIMEOUT:-240} python benchmarks/env_throughput.py --preset gpu_rl --env-only \
        --envs $n --task ${TASK:-square} --steps 10 --json "$OUT/env_rate_$n.json" 2>&1 | tail -n 1
    done
    ;;
esac
