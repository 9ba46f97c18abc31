#!/usr/bin/env bash
# Mutation testing of the model, the control laws, the metrics and the PSO (docs/testing.md):
# cargo-mutants changes one operator, constant or return value at a time and runs the crate's
# tests; a mutant that no test catches ("missed") is a law no test pins. Not part of CI.
#
#   scripts/mutants.sh                    # laws, model and scoring (42 min on 2 quiet cores)
#   scripts/mutants.sh laws kinematics    # the groups named (see below)
#   scripts/mutants.sh laws -- --iterate  # anything after -- goes to cargo mutants
#
# Results: target/mutants/{package,lib}/mutants.out/{caught,missed,timeout,unviable}.txt and outcomes.json,
# and a line here. Exit code: 0 when no mutant was missed, 1 otherwise, 2 for an unknown group.
set -euo pipefail

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
command -v cargo-mutants >/dev/null || cargo install --locked cargo-mutants

declare -A files=(
  [laws]="controller/src/astsmc.rs controller/src/bsmc.rs controller/src/pid.rs controller/src/super_twisting.rs controller/src/model.rs"
  [model]="plant/src/dynamics.rs plant/src/mixer.rs plant/src/plant.rs"
  [scoring]="metrics/src/lib.rs tuner/src/fitness.rs tuner/pso/src/lib.rs"
  [kinematics]="plant/src/attitude.rs"
  [failsafe]="plant/src/failsafe.rs"
)
# The default took 42 min with -j 2 on 2 quiet cores (docs/testing.md); kinematics and failsafe
# add about as much again.
default=(laws model scoring)
lib_only=(scoring)

groups=()
extra=()
while (($#)); do
  case "$1" in
    --) shift; extra=("$@"); break ;;
    *)
      [[ -n "${files[$1]:-}" ]] || { echo "mutants.sh: unknown group '$1' (${!files[*]})" >&2; exit 2; }
      groups+=("$1"); shift ;;
  esac
done
((${#groups[@]})) || groups=("${default[@]}")
# Two mutants at a time (one per core) unless told otherwise.
jobs_given=0
for a in "${extra[@]}"; do
  case "$a" in -j|-j[0-9]*|--jobs|--jobs=*) jobs_given=1 ;; esac
done
((jobs_given)) || extra=(--jobs 2 "${extra[@]}")

# One run per kind of test scope: one baseline build each, mutants in source order. The
# scoring group runs its crates' unit tests only: the tuner's integration tests fly processes
# and would take a minute per mutant.
run() {
  local name="$1"; shift
  local args=() g f
  for g in "${groups[@]}"; do
    local scope=package
    [[ " ${lib_only[*]} " == *" $g "* ]] && scope=lib
    [[ "$scope" == "$name" ]] || continue
    for f in ${files[$g]}; do args+=(--file "$f"); done
  done
  ((${#args[@]})) || return 0
  local out="target/mutants/$name" start status=0
  mkdir -p "$out"
  start=$(date +%s)
  if [[ "$name" == lib ]]; then
    cargo mutants "${args[@]}" --output "$out" "${extra[@]}" -- --lib || status=$?
  else
    cargo mutants "${args[@]}" --output "$out" "${extra[@]}" || status=$?
  fi
  local dir="$out/mutants.out"
  count() { if [[ -f "$dir/$1.txt" ]]; then wc -l <"$dir/$1.txt"; else echo 0; fi; }
  echo "mutants.sh: $name tests: $(count caught) caught, $(count missed) missed, $(count timeout) timeout, $(count unviable) unviable in $(($(date +%s) - start)) s"
  # cargo mutants exits 2 when mutants were missed, 3 on timeouts; anything else is a failure.
  case $status in
    0) ;;
    2|3) missed_any=1 ;;
    *) echo "mutants.sh: cargo mutants failed (exit $status)" >&2; exit 1 ;;
  esac
}
missed_any=0
run package
run lib
exit $missed_any
