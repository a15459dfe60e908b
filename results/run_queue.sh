#!/usr/bin/env bash
# Train protocol jobs one after another and commit each finished job's records at once.
# Usage: results/run_queue.sh TARGET:JOB [TARGET:JOB ...]   (e.g. table2:macph readings-navigation:navigation-macph-staging)
# Resumable: a rerun skips finished jobs and resumes interrupted ones (macph reproduce does).
# More runs under another base seed: OUT=results/scale1-seed1000 SEED=1000 results/run_queue.sh table2:navigation-macph
set -u
cd "$(dirname "$0")/.."
OUT=${OUT:-results/scale1}
SEED=${SEED:-0}
for item in "$@"; do
  target=${item%%:*}; job=${item#*:}
  echo "$(date +%FT%T) start $target $job"
  if .venv/bin/macph reproduce "$target" --only "$job" --out "$OUT" --runs 5 --seed "$SEED"; then
    # only this job's records and the protocol's report: another job of the same protocol may still be running
    paths=("$OUT/$target/$job" "$OUT/$target/report" "$OUT/$target/protocol.json")
    for try in 1 2 3 4 5 6; do
      git add -- "${paths[@]}" && \
      git commit -q -m "Results: $target $job at the paper's scale (5 runs, base seed $SEED, $OUT)" -- "${paths[@]}" && break
      sleep 7
    done
    echo "$(date +%FT%T) done $target $job"
  else
    echo "$(date +%FT%T) FAILED $target $job"
  fi
done
