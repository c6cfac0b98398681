#!/bin/bash
# Rewrite the learning reports and chapter-5 figures under results/ from the databases in
# results/reproduction/ (read-only: nothing is written to a database). Run from the repository
# root after `make demo`:  results/regenerate.sh
#
# Fails loudly: any failing command stops the script with its status, and every report or figure is
# written to a temporary file first and moved into place only when the command that makes it
# succeeded, so a failure leaves the previous file as it was (never a half-written one).
set -Eeuo pipefail
T=${TASKEXP:-.venv/bin/taskexp}
R=results/reproduction

if [[ ! -x "$T" ]]; then
  echo "error: $T not found or not executable; run \`make demo\` first (or set TASKEXP=path/to/taskexp)" >&2
  exit 1
fi
for db in planar.sqlite planar_full.sqlite planar_equivalence.sqlite entropy.sqlite tiago_reach.sqlite tiago_shelf.sqlite \
          tiago_shelf_v1.sqlite planar_full_policies.sqlite tiago_reach_mujoco.sqlite tiago_reach_v1_mujoco.sqlite \
          reach_panda_mujoco.sqlite; do
  if [[ ! -f "$R/$db" ]]; then
    echo "error: database $R/$db not found (run from the repository root)" >&2
    exit 1
  fi
done

TMP=$(mktemp -d results/.regenerate.XXXXXX)
trap 'rm -rf "$TMP"' EXIT
trap 'echo "error: results/regenerate.sh failed at line $LINENO (status $?): $BASH_COMMAND" >&2' ERR

write() {  # write FILE FUNCTION [args...]: FUNCTION's standard output into FILE, only if it succeeds
  local file=$1; shift
  local tmp="$TMP/$(basename "$file")"
  "$@" > "$tmp"
  mv "$tmp" "$file"
}

figure() {  # figure FILE taskexp-arguments...: draw into a temporary file, then move it into place
  local file=$1; shift
  local tmp="$TMP/$(basename "$file")"
  "$T" "$@" --out "$tmp" >&2
  mv "$tmp" "$file"
}

report() {  # report [taskexp report options...]: one table, its notes on standard error kept with it
  local err="$TMP/stderr"
  "$T" report "$@" 2> "$err" || { cat "$err" >&2; return 1; }
  cat "$err"
}

tables() {  # tables ENV TITLE INTRO DB [report options...]: the three learning tables as one markdown file
  local env=$1 title=$2 intro=$3 db=$4; shift 4
  printf '# %s\n\n%s\n\n' "$title" "$intro"
  for table in success performance action-norm; do
    report --table "$table" --env "$env" --compare thesis --format markdown --db "$db" "$@"
    echo
  done
}

VERDICTS='Verdicts: ✓ agrees only where an equivalence test (TOST, α = 0.05) puts the difference inside the margin (success ± 10 percentage points, performance ± 10 % of the task'"'"'s best thesis performance, action norm ± 10 % of the thesis value), ✗ differs where the difference test rejects (Welch'"'"'s t-test with the thesis'"'"' standard deviation reconstructed from its 95 % half-width and n = 25; Boschloo'"'"'s exact test for success), ? undecided otherwise (hover a verdict cell for the difference, both p-values and the smallest difference detectable with 80 % power; all numbers in `--format csv` and `--format json`). Margins and their reasons: `taskexp/reporting/verdicts.py`.'

# Chapter 5: the shelf (docs/reproduction_shelf.md)
shelf() {
  printf '# TIAGo shelf (thesis ch. 5): final metrics of PPO, RRL and TSB, 1 M steps per run (thesis: 3 M)\n\n'
  printf 'Database `%s/tiago_shelf.sqlite`; runs and discussion: `docs/reproduction_shelf.md`. The thesis reports no table for the shelf, so there is nothing to compare cell by cell; its claims are in `claims_shelf.md`.\n\n' "$R"
  for mode in stochastic deterministic; do
    for table in performance success action-norm; do
      report --table "$table" --env tiago-shelf --eval "$mode" --format markdown --db "$R/tiago_shelf.sqlite"
      echo
    done
  done
}
write results/reproduction_shelf.md shelf
write results/claims_shelf.md report --table claims --env tiago-shelf --format markdown --db "$R/tiago_shelf.sqlite"
figure results/fig5_4_shelf_curves.png plot curves --env tiago-shelf --method ppo,rrl,tsb --db "$R/tiago_shelf.sqlite"
figure results/fig5_8_bias_inits.png plot curves --env tiago-shelf --method tsb --bias-init well-informed,shifted,wide \
    --zoom 300000 --db "$R/tiago_shelf.sqlite"
figure results/fig5_5_6_bias_seed0.png plot bias --env tiago-shelf --seed 0 --db "$R/tiago_shelf.sqlite"
figure results/fig5_7_bias_init.png show --env tiago-shelf --bias-init well-informed,shifted,wide

# Chapter 5 on the v1 shelf (TIAGo++ right arm), 3 M steps: grows as its sweep resumes (docs/reproduction_shelf.md)
shelf_v1() {
  printf '# TIAGo shelf v1 (thesis ch. 5): final metrics of PPO, RRL and TSB, 3 M steps per run\n\n'
  printf 'Database `%s/tiago_shelf_v1.sqlite` (PPO, RRL, TSB well-informed, shifted and wide, 3 M steps, SB3 trainer; seeds per cell in brackets, the 25-seed sweep resumes); the robot and scene: `docs/tiago.md` § "The shelf (v1)"; discussion: `docs/reproduction_shelf.md`. The thesis reports no table for the shelf; its claims are in `claims_shelf_v1.md`.\n\n' "$R"
  for mode in stochastic deterministic; do
    for table in performance success action-norm; do
      report --table "$table" --env tiago-shelf-v1 --eval "$mode" --format markdown --db "$R/tiago_shelf_v1.sqlite"
      echo
    done
  done
}
write results/reproduction_shelf_v1.md shelf_v1
write results/claims_shelf_v1.md report --table claims --env tiago-shelf-v1 --format markdown --db "$R/tiago_shelf_v1.sqlite"
figure results/fig5_4_shelf_v1_curves.png plot curves --env tiago-shelf-v1 --method ppo,rrl,tsb --db "$R/tiago_shelf_v1.sqlite"
figure results/fig5_5_6_bias_seed0_v1.png plot bias --env tiago-shelf-v1 --seed 0 --db "$R/tiago_shelf_v1.sqlite"
figure results/fig5_7_bias_init_v1.png show --env tiago-shelf-v1 --bias-init well-informed,shifted,wide
# Fig. 5.8 on v1 (the legend's [n] says how many seeds of each initialisation are stored so far)
figure results/fig5_8_bias_inits_v1.png plot curves --env tiago-shelf-v1 --method tsb --bias-init well-informed,shifted,wide --zoom 300000 --db "$R/tiago_shelf_v1.sqlite"

# TIAGo reaching, Tables A.4-A.6 reduced (docs/reproduction.md)
write results/reproduction_tiago_reach.md tables tiago-reach \
  "TIAGo reaching: reduced reproduction of thesis Tables A.4–A.6, with a verdict per cell" \
  "Runs: \`taskexp sweep --env tiago-reach --method taas,ppo --nsr 0,50,90,100 --std 1.0,0.3 --seeds 5 --steps 1000000 --trainer batched\`, database \`$R/tiago_reach.sqlite\` (its one older SB3 run is not shown: \`--trainer batched\`). Discussion: \`docs/reproduction.md\`. $VERDICTS" \
  "$R/tiago_reach.sqlite" --trainer batched
write results/claims_tiago_reach.md report --table claims --env tiago-reach --trainer batched --format markdown \
  --db "$R/tiago_reach.sqlite"

# Does the simulator matter? (docs/tiago.md) The v0 grid on MuJoCo against the same grid on PyBullet, unpaired
# and paired by seed
physics_tiago_reach() {
  local pb="$R/tiago_reach.sqlite" mj="$R/tiago_reach_mujoco.sqlite"
  printf '# TIAGo reaching: MuJoCo against PyBullet (the reduced grid, same robot v0, 5 seeds)\n\n'
  printf 'Runs: `taskexp sweep --env tiago-reach --method taas,ppo --nsr 0,50,90,100 --std 1.0,0.3 --seeds 5 --steps 1000000` on PyBullet (`%s`, batched trainer) and the same with `--physics mujoco` (`%s`). Discussion and the rule for the default engine: `docs/tiago.md` § "Does the simulator matter?".\n\n' "$pb" "$mj"
  printf '`taskexp report --table physics --env tiago-reach --format markdown --db %s --db %s`:\n\n' "$pb" "$mj"
  report --table physics --env tiago-reach --format markdown --db "$pb" --db "$mj"
  printf '\nPaired by seed (a seed is one trial: goal, start and initial network; `--paired`):\n\n'
  report --table physics --paired --env tiago-reach --format markdown --db "$pb" --db "$mj"
}
write results/physics_tiago_reach.md physics_tiago_reach
figure results/physics_tiago_reach_curves.png plot physics --env tiago-reach \
  --db "$R/tiago_reach.sqlite" --db "$R/tiago_reach_mujoco.sqlite"

# TIAGo reaching v1 (the TIAGo++ right arm) on MuJoCo: the reduced grid with the correlated-noise baselines beside it
tiago_reach_v1_mujoco() {
  local db="$R/tiago_reach_v1_mujoco.sqlite"
  tables tiago-reach-v1 "TIAGo reaching v1 (TIAGo++ right arm) on MuJoCo: Tables A.4–A.6 with colored noise and gSDE beside them" \
    "Runs: the full tables' command \`taskexp sweep --env tiago-reach-v1 --physics mujoco --method taas,ppo --nsr 0,50,90,99.9,100 --std 1.0,0.7,0.5,0.4,0.3,0.2,0.1 --seeds 25 --steps 1000000\`, as far as it got (every cell at 5 seeds or more: \`--seeds 5\` finds all its runs; the Std 1.0 and 0.3 × NSR 0/50/90/100 % + PPO cells at 10: \`--nsr 0,50,90,100 --std 1.0,0.3 --seeds 10\`), and \`taskexp sweep --env tiago-reach-v1 --physics mujoco --method colored,gsde --beta 1 --std 1.0,0.3 --seeds 5 --steps 1000000 --trainer batched\`, database \`$db\` (batched trainer). The v0 robot's grid: \`results/reproduction_tiago_reach.md\` (PyBullet) and \`results/physics_tiago_reach.md\` (both engines). Discussion: \`docs/reproduction.md\`, \`docs/baselines.md\`. Verdicts only for the thesis' columns (TAAS, PPO). $VERDICTS" \
    "$db"
  for other in colored:beta=1 gsde ppo; do
    printf '\nProbability that a TAAS run with NSR 50 %% scores a higher performance than a run of %s (`taskexp report --table improvement --env tiago-reach-v1 --a taas:nsr=50 --b %s --format markdown --db %s`):\n\n' "$other" "$other" "$db"
    report --table improvement --env tiago-reach-v1 --a taas:nsr=50 --b "$other" --format markdown --db "$db"
  done
  printf '\n## Beside it: the old robot (v0, single-arm TIAGo frames) on MuJoCo, the same cells\n\n'
  printf 'Runs: `taskexp sweep --env tiago-reach --physics mujoco --method taas,ppo --nsr 0,50,90,100 --std 1.0,0.3 --seeds 5 --steps 1000000`, database `%s`.\n\n' "$R/tiago_reach_mujoco.sqlite"
  for table in success performance action-norm; do
    report --table "$table" --env tiago-reach --compare thesis --format markdown --db "$R/tiago_reach_mujoco.sqlite"
    echo
  done
}
write results/reproduction_tiago_reach_v1_mujoco.md tiago_reach_v1_mujoco
write results/claims_tiago_reach_v1_mujoco.md report --table claims --env tiago-reach-v1 --format markdown \
  --db "$R/tiago_reach_v1_mujoco.sqlite"

# Beyond TIAGo: TAAS against PPO on Panda reaching, on MuJoCo (docs/arms.md); the thesis has no Panda tables
reach_panda_mujoco() {
  local db="$R/reach_panda_mujoco.sqlite" panda=(--env reach --robot panda)
  printf '# Panda reaching on MuJoCo: TAAS at 0/50/90/100 %% NSR against PPO (Std 1.0 and 0.3, 5 seeds, 1 M steps)\n\n'
  printf 'Runs: `taskexp sweep --env reach --robot panda --physics mujoco --method taas,ppo --nsr 0,50,90,100 --std 1.0,0.3 --seeds 5 --steps 1000000`, database `%s` (batched trainer). The thesis has no Panda tables, so no cell has a verdict against it; the statistics are the comparisons below. Discussion: `docs/arms.md`.\n\n' "$db"
  for table in success performance action-norm; do
    report --table "$table" "${panda[@]}" --format markdown --db "$db"
    echo
  done
  for nsr in 0 50 90 100; do
    printf '\nProbability that a TAAS run with NSR %s %% scores a higher performance than a PPO run (`taskexp report --table improvement --env reach --robot panda --a taas:nsr=%s --b ppo --format markdown --db %s`):\n\n' "$nsr" "$nsr" "$db"
    report --table improvement "${panda[@]}" --a "taas:nsr=$nsr" --b ppo --format markdown --db "$db"
  done
  printf "\n## The thesis' TIAGo-reaching claims checked on the Panda\n\n"
  printf '`taskexp report --table claims --env reach --robot panda --claims-of tiago-reach --format markdown --db %s`:\n\n' "$db"
  report --table claims "${panda[@]}" --claims-of tiago-reach --format markdown --db "$db"
}
write results/reproduction_reach_panda_mujoco.md reach_panda_mujoco

# Planar, the reduced reproduction of Tables 4.1-4.3 (first round, SB3, 10 seeds)
planar_reduced() {
  local db="$R/planar.sqlite"
  tables planar-reach "Planar reaching: reduced reproduction of thesis Tables 4.1–4.3, with a verdict per cell" \
    "Runs: \`taskexp sweep --env planar-reach --nsr 0,50,90,100 --std 1.0,0.3 --seeds 10 --steps 500000\` and \`taskexp sweep --env planar-reach --method ppo --std 1.0,0.3 --seeds 10 --steps 500000\` (the PPO column), database \`$db\` (schema 1, read as is; first run with \`--seeds 5\`, then resumed with \`--seeds 10\`). Discussion: \`docs/reproduction.md\`. Each table is \`taskexp report --table success|performance|action-norm --env planar-reach --compare thesis --format markdown --db $db\`; a verdict compares our 10 seeds with the thesis' 25 trials. $VERDICTS" \
    "$db"
  printf 'Interquartile means with stratified-bootstrap 95 %% intervals (`taskexp report --table performance --env planar-reach --stat iqm --format markdown --db %s`; Agarwal et al. 2021). Failed trials pull the mean down; the IQM is robust to them:\n\n' "$db"
  report --table performance --env planar-reach --stat iqm --format markdown --db "$db"
  printf '\nProbability that a TAAS run with NSR 50 %% scores a higher performance than a PPO run (`taskexp report --table improvement --env planar-reach --a taas:nsr=50 --b ppo --format markdown --db %s`):\n\n' "$db"
  report --table improvement --env planar-reach --a taas:nsr=50 --b ppo --format markdown --db "$db"
  printf "\nDeterministic evaluation (mean action), for comparison (\`--eval deterministic\`, no verdicts: the thesis' numbers are of the stochastic policy):\n\n"
  for table in success performance action-norm; do
    report --table "$table" --env planar-reach --eval deterministic --format markdown --db "$db"
    echo
  done
}
write results/reproduction_planar.md planar_reduced
claims_planar() {
  printf "# Planar reaching: the thesis' claims checked against our results\n\n"
  printf '`taskexp report --table claims --env planar-reach --format markdown --db %s/planar.sqlite --db %s/entropy.sqlite` (learning runs: the reduced reproduction, 10 seeds per cell; entropy: `results/entropy_planar.md`, norm scaling `mean`). How each claim is decided: `docs/reproduction.md`.\n\n' "$R" "$R"
  report --table claims --env planar-reach --format markdown --db "$R/planar.sqlite" --db "$R/entropy.sqlite"
}
write results/claims_planar.md claims_planar

# Planar, the full Tables A.1-A.3
write results/reproduction_planar_full.md tables planar-reach \
  "Planar reaching: the full thesis Tables A.1–A.3 (batched trainer, 25 seeds per cell)" \
  "Runs: \`taskexp sweep --env planar-reach --method taas,ppo --nsr 0,50,90,99.9,100 --std 1.0,0.7,0.5,0.4,0.3,0.2,0.1 --seeds 25 --steps 500000 --trainer batched\` (complete: 1,050 runs; the colored-noise and gSDE columns beside them: \`results/baselines_planar.md\`), database \`$R/planar_full.sqlite\`. Discussion: \`docs/reproduction.md\`. $VERDICTS" \
  "$R/planar_full.sqlite"
write results/claims_planar_full.md report --table claims --env planar-reach --format markdown \
  --db "$R/planar_full.sqlite" --db "$R/entropy.sqlite"

# Colored noise beside TAAS and PPO (docs/baselines.md § "The comparison"): the colored runs are stored in
# planar_full.sqlite beside the TAAS and PPO runs of Tables A.1-A.3
baselines_planar() {
  local db="$R/planar_full.sqlite"
  printf '# Planar reaching: colored (pink, red) action noise and gSDE beside TAAS and PPO\n\n'
  printf 'Runs: the TAAS and PPO columns of Tables A.1–A.3 (25 seeds per cell) and `taskexp sweep --env planar-reach --method colored --beta 1 --std 1.0,0.7,0.5,0.4,0.3,0.2,0.1 --seeds 25 --steps 500000 --trainer batched` and `... --beta 2 --std 1.0,0.3 ...`, and gSDE (`taskexp sweep --env planar-reach --method gsde --std 1.0,0.7,0.5,0.4,0.3,0.2,0.1 --seeds 25 --steps 500000 --trainer batched`; its 10 SB3 runs at Std 1.0 and 0.3, `--trainer sb3`, are stored beside them and compared in `results/trainers_planar.md`), database `%s` (batched trainer, 500 k steps per run). Discussion: `docs/baselines.md`. No thesis numbers exist for colored noise: no verdicts.\n\n' "$db"
  for table in success performance action-norm; do
    report --table "$table" --env planar-reach --format markdown --db "$db"
    echo
  done
  printf 'Interquartile means with stratified-bootstrap 95 %% intervals (`--stat iqm`):\n\n'
  report --table performance --env planar-reach --stat iqm --format markdown --db "$db"
  for other in colored:beta=1 colored:beta=2 gsde ppo; do
    printf '\nProbability that a TAAS run with NSR 50 %% scores a higher performance than a run of %s (`taskexp report --table improvement --env planar-reach --a taas:nsr=50 --b %s --format markdown --db %s`):\n\n' "$other" "$other" "$db"
    report --table improvement --env planar-reach --a taas:nsr=50 --b "$other" --format markdown --db "$db"
  done
}
write results/baselines_planar.md baselines_planar

# The action-norm question (docs/action_norm.md): every candidate definition against the thesis' cells, on the
# retrain with stored policies
action_norms() {
  printf "# The action-norm question: every candidate definition against the thesis' Table A.3 cells\n\n"
  printf '`taskexp report --table action-norms --env planar-reach --format markdown --db %s/planar_full_policies.sqlite` (the planar grid retrained with stored policies, 10 seeds per cell, 25 in four; candidates, predictions and discussion: `docs/action_norm.md`).\n\n' "$R"
  report --table action-norms --env planar-reach --format markdown --db "$R/planar_full_policies.sqlite"
}
write results/action_norms_planar_full.md action_norms

# The batched trainer against the SB3 reference
write results/trainers_planar.md report --table trainers --env planar-reach --format markdown \
  --db "$R/planar_equivalence.sqlite" --db "$R/planar_full.sqlite"
figure results/trainers_planar_curves.png plot trainers --env planar-reach \
  --db "$R/planar_equivalence.sqlite" --db "$R/planar_full.sqlite"
# ... and against the SB3 runs of the reduced reproduction (first-round code, evaluation every 5 updates)
write results/trainers_planar_round1.md report --table trainers --env planar-reach --format markdown \
  --db "$R/planar.sqlite" --db "$R/planar_full.sqlite"
# The results site: every table above with its verdicts, the claims, the runs behind each cell and the figures,
# on one self-contained page (written to a temporary folder, moved into place when complete)
"$T" site --db "$R/planar_full.sqlite" --db "$R/tiago_reach.sqlite" --db "$R/tiago_shelf.sqlite" --db "$R/tiago_shelf_v1.sqlite" \
  --db "$R/tiago_reach_mujoco.sqlite" --db "$R/tiago_reach_v1_mujoco.sqlite" --db "$R/reach_panda_mujoco.sqlite" \
  --db "$R/entropy.sqlite" --db "$R/planar_equivalence.sqlite" --figures results --out "$TMP/site" >&2
mkdir -p results/site && mv "$TMP/site/index.html" results/site/index.html
echo "results/ regenerated"
