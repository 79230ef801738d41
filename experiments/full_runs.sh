#!/usr/bin/env bash
# The full runs behind the results docs (see docs/experiments.md for times and outputs).
# Run from the repository root on a quiet machine: bash experiments/full_runs.sh [which...]
# which: exp1 prelim forms algorithms vision exp2 (default: all six, in that order). Each is
# resumable: rerun the same line after an interruption and finished runs (for exp2, finished
# seeds) are not run again.
set -euo pipefail
cd "$(dirname "$0")/.."
SPCOAE=${SPCOAE:-.venv/bin/spcoae}
HOMES=${HOMES:-../shared/datasets/sigverse_3ldk}
WORKERS=${WORKERS:-2}
OUT=${OUT:-runs}

for which in "${@:-exp1 prelim forms algorithms vision exp2}"; do
  for job in $which; do
    case "$job" in
      exp1)  # the paper's Experiment I: five methods, five homes, ten trials
        "$SPCOAE" exp1 --homes "$HOMES" --out "$OUT/exp1" --workers "$WORKERS" ;;
      prelim)  # Appendix C: patterns A-H, K, L on 3LDK_05; one worker so that times are clean
        "$SPCOAE" prelim --home 3LDK_05 --out "$OUT/prelim" --workers 1 ;;
      forms)  # the three IG forms, with and without the travel cost
        "$SPCOAE" exp1 --homes "$HOMES" --out "$OUT/forms" --workers "$WORKERS" \
          --methods ig,ig:conditional,ig:bayes,ig-cost,ig-cost:conditional,ig-cost:bayes ;;
      algorithms)  # Algorithm 2 (IG) against Algorithm 3 (entropy), both at R = 100
        "$SPCOAE" exp1 --homes "$HOMES" --out "$OUT/algorithms" --workers "$WORKERS" \
          --methods ig@R=100,ig-cost@R=100,entropy@R=100,entropy-cost@R=100 ;;
      vision)  # position + words against + image features, SIGVerse teaching points, R = 300
        "$SPCOAE" exp1 --homes "$HOMES" --out "$OUT/vision" --workers "$WORKERS" \
          --mode teaching --particles 300 \
          --methods ig-cost@sampler=pooled,ig-cost+vision@sampler=pooled,random,random+vision ;;
      exp2)  # Experiment II on flat6 (100 steps, revisits, real sentences), 10 seeds per
        # planner, each with and without the sentence embedding (the [language] extra)
        for planner in ig ig-cost epig random; do
          case "$planner" in
            ig|ig-cost) options=(--ig-form bayes --set planner.sampler=pooled) ;;
            *) options=() ;;
          esac
          for modality in words embedding; do
            extra=(); [ "$modality" = embedding ] && extra=(--modality embedding)
            "$SPCOAE" exp2 --out "$OUT/exp2/$planner-$modality" --seeds 10 --planner "$planner" \
              "${options[@]}" "${extra[@]}" --threads 1 --quiet
          done
        done ;;
      *) echo "unknown run '$job' (exp1, prelim, forms, algorithms, vision, exp2)" >&2; exit 2 ;;
    esac
  done
done
