#!/bin/bash
# Rewrite the learning reports and chapter-5 figures under results/ from the databases in
# results/reproduction/ (read-only: nothing is written to a database). Run from the repository
# root after `make demo`:  results/regenerate.sh
set -euo pipefail
T=${TASKEXP:-.venv/bin/taskexp}
R=results/reproduction

tables() {  # tables ENV TITLE INTRO DB [report options...]: the three learning tables as one markdown file
  local env=$1 title=$2 intro=$3 db=$4; shift 4
  printf '# %s\n\n%s\n\n' "$title" "$intro"
  for table in success performance action-norm; do
    "$T" report --table "$table" --env "$env" --compare thesis --format markdown --db "$db" "$@" 2>&1
    echo
  done
}

# Chapter 5: the shelf (docs/reproduction_shelf.md)
{
  printf '# TIAGo shelf (thesis ch. 5): final metrics of PPO, RRL and TSB, 1 M steps per run (thesis: 3 M)\n\n'
  printf 'Database `%s/tiago_shelf.sqlite`; runs and discussion: `docs/reproduction_shelf.md`. The thesis reports no table for the shelf, so there is nothing to compare cell by cell; its claims are in `claims_shelf.md`.\n\n' "$R"
  for mode in stochastic deterministic; do
    for table in performance success action-norm; do
      "$T" report --table "$table" --env tiago-shelf --eval "$mode" --format markdown --db "$R/tiago_shelf.sqlite" 2>&1
      echo
    done
  done
} > results/reproduction_shelf.md
"$T" report --table claims --env tiago-shelf --format markdown --db "$R/tiago_shelf.sqlite" > results/claims_shelf.md
"$T" plot curves --env tiago-shelf --method ppo,rrl,tsb --db "$R/tiago_shelf.sqlite" --out results/fig5_4_shelf_curves.png
"$T" plot curves --env tiago-shelf --method tsb --bias-init well-informed,shifted,wide --zoom 300000 \
    --db "$R/tiago_shelf.sqlite" --out results/fig5_8_bias_inits.png
"$T" plot bias --env tiago-shelf --seed 0 --db "$R/tiago_shelf.sqlite" --out results/fig5_5_6_bias_seed0.png
"$T" show --env tiago-shelf --bias-init well-informed,shifted,wide --out results/fig5_7_bias_init.png

# TIAGo reaching, Tables A.4-A.6 reduced (docs/reproduction.md)
tables tiago-reach "TIAGo reaching: reduced reproduction of thesis Tables A.4–A.6, with a verdict per cell" \
  "Runs: \`taskexp sweep --env tiago-reach --method taas,ppo --nsr 0,50,90,100 --std 1.0,0.3 --seeds 5 --steps 1000000 --trainer batched\`, database \`$R/tiago_reach.sqlite\` (its one older SB3 run is not shown: \`--trainer batched\`). Discussion: \`docs/reproduction.md\`. Verdicts as in \`reproduction_planar.md\`." \
  "$R/tiago_reach.sqlite" --trainer batched > results/reproduction_tiago_reach.md
"$T" report --table claims --env tiago-reach --trainer batched --format markdown --db "$R/tiago_reach.sqlite" \
  > results/claims_tiago_reach.md

# Planar, the full Tables A.1-A.3
tables planar-reach "Planar reaching: the full thesis Tables A.1–A.3 (batched trainer, 25 seeds per cell)" \
  "Runs: \`taskexp sweep --env planar-reach --method taas,ppo --nsr 0,50,90,99.9,100 --std 1.0,0.7,0.5,0.4,0.3,0.2,0.1 --seeds 25 --steps 500000 --trainer batched\` (complete: 1,050 runs), database \`$R/planar_full.sqlite\`. Discussion: \`docs/reproduction.md\`." \
  "$R/planar_full.sqlite" > results/reproduction_planar_full.md
"$T" report --table claims --env planar-reach --format markdown --db "$R/planar_full.sqlite" --db "$R/entropy.sqlite" \
  > results/claims_planar_full.md

# The batched trainer against the SB3 reference
"$T" report --table trainers --env planar-reach --format markdown \
  --db "$R/planar_equivalence.sqlite" --db "$R/planar_full.sqlite" > results/trainers_planar.md
"$T" plot trainers --env planar-reach --db "$R/planar_equivalence.sqlite" --db "$R/planar_full.sqlite" \
  --out results/trainers_planar_curves.png
# ... and against the SB3 runs of the reduced reproduction (first-round code, evaluation every 5 updates)
"$T" report --table trainers --env planar-reach --format markdown \
  --db "$R/planar.sqlite" --db "$R/planar_full.sqlite" > results/trainers_planar_round1.md
echo "results/ regenerated"
