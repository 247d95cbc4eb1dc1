#!/usr/bin/env bash
# Mutation testing (mutmut 3) of the modules where results are decided, each against the
# tests that mirror it. Not part of CI; run it after changing a module or its tests.
#
#   bash scripts/mutation.sh                      # every module below (about an hour)
#   bash scripts/mutation.sh sim/success.py ...   # some of them (paths under src/langpolicy/)
#
# Each module is mutated in a scratch copy of the working tree (so the checkout, which others
# may be editing, is never touched), under `nice -n 19`, with at most JOBS (default 2) mutants
# tested at once. The report goes to OUT (default /tmp/langpolicy-mutation-report, outside the
# checkout): one <module>.txt per module (mutmut's stats and every mutant that was not
# killed, with its diff) and summary.md, the table docs/testing.md copies.
# Kill rate = (killed + timeout) / (mutants - skipped); a mutant with no test counts as
# surviving.
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$(pwd)
OUT=${OUT:-${TMPDIR:-/tmp}/langpolicy-mutation-report}
JOBS=${JOBS:-2}
mkdir -p "$OUT"
OUT=$(cd "$OUT" && pwd)
. .venv/bin/activate
export MUJOCO_GL=${MUJOCO_GL:-egl}

# module (under src/langpolicy/) -> the tests that mirror it
declare -A TESTS=(
  [evaluate/metrics.py]="tests/evaluate/test_metrics.py tests/evaluate/test_metrics_properties.py"
  [evaluate/runner.py]="tests/evaluate/test_runner_rules.py tests/evaluate/test_runner_grounding.py"
  [evaluate/selection.py]="tests/evaluate/test_selection.py"
  [sim/success.py]="tests/sim/test_success.py"
  [lang/describe.py]="tests/lang/test_describe.py tests/lang/test_sentence_space.py tests/lang/test_properties.py tests/grounding/test_resolve.py"
  [lang/tokenize.py]="tests/lang/test_tokenize.py tests/lang/test_properties.py"
  [data/shards.py]="tests/data/test_shards.py tests/data/test_roundtrip_properties.py"
  [perception/detection.py]="tests/perception/test_detection.py tests/perception/test_matching_properties.py"
  [policy/primitives.py]="tests/policy/test_primitives.py"
  [policy/losses.py]="tests/policy/test_losses.py tests/policy/test_objective.py"
  [grounding/*]="tests/grounding"
  [grounding/resolve.py]="tests/grounding/test_resolve.py tests/grounding/test_negation.py"
  [grounding/colors.py]="tests/grounding/test_colors.py"
  [grounding/parser.py]="tests/grounding/test_parser.py tests/grounding/test_lexicon.py"
  [grounding/train.py]="tests/grounding/test_train.py"
  [grounding/env.py]="tests/grounding/test_env.py"
  [grounding/lexicon.py]="tests/grounding/test_lexicon.py"
  [grounding/spelling.py]="tests/grounding/test_spelling.py"
  [grounding/ordinal.py]="tests/grounding/test_ordinal.py"
  [grounding/noun_kind.py]="tests/grounding/test_noun_kind.py"
  [grounding/attended.py]="tests/grounding/test_attended.py"
)
ORDER=(evaluate/metrics.py evaluate/runner.py sim/success.py lang/describe.py lang/tokenize.py
       data/shards.py perception/detection.py policy/primitives.py policy/losses.py grounding/*)

modules=("$@")
[ ${#modules[@]} -gt 0 ] || modules=("${ORDER[@]}")
python -c "import mutmut" 2>/dev/null || { echo "mutmut is missing: pip install -e '.[dev]'" >&2; exit 1; }
mkdir -p "$OUT"
scratch=$(mktemp -d "${TMPDIR:-/tmp}/langpolicy-mutation.XXXXXX")
trap 'rm -rf "$scratch"' EXIT

toml_list() { printf '"%s", ' "$@" | sed 's/, $//'; }

summary="$OUT/summary.md"
{
  echo "| module | mutants | killed | timeout | survived | no tests | skipped | kill rate | minutes |"
  echo "|---|---|---|---|---|---|---|---|---|"
} > "$summary.new"

for module in "${modules[@]}"; do
  tests=${TESTS[$module]:-}
  if [ -z "$tests" ]; then
    echo "unknown module $module; known: ${ORDER[*]}" >&2
    exit 2
  fi
  name=${module//\//.}
  name=${name//\*/all}
  test_paths=()
  for t in $tests; do [ -e "$t" ] && test_paths+=("$t"); done  # those present in this checkout
  if ! compgen -G "src/langpolicy/$module" >/dev/null || [ ${#test_paths[@]} -eq 0 ]; then
    echo "$module: not here (module or tests missing), skipped"
    echo "| $module | not run: module or its tests missing | | | | | | | |" >> "$summary.new"
    continue
  fi
  work="$scratch/$name"
  mkdir -p "$work"
  # the working tree as git sees it (tracked and untracked, not ignored), without mutmut's dirs
  git ls-files -z --cached --others --exclude-standard \
    | grep -zv -e '^mutants/' -e '^mutation-report/' \
    | tar --null --ignore-failed-read -T - -cf - 2>/dev/null | tar -xf - -C "$work"
  sed -i '/^\[tool\.mutmut\]/,/^\[/{/^\[tool\.mutmut\]/d;/^\[/!d}' "$work/pyproject.toml"
  cat >> "$work/pyproject.toml" <<EOF

[tool.mutmut]
source_paths = ["src/"]
only_mutate = ["src/langpolicy/$module"]
pytest_add_cli_args_test_selection = [$(toml_list "${test_paths[@]}")]
pytest_add_cli_args = ["-q", "-p", "no:cacheprovider", "-W", "ignore::DeprecationWarning"]
process_isolation = "forkserver"
use_git_change_detection = false
EOF
  echo "== $module against ${test_paths[*]}"
  start=$(date +%s)
  (cd "$work" && nice -n 19 mutmut run --max-children "$JOBS" > "$work/run.log" 2>&1) || {
    echo "$module: mutmut failed; the end of its log:" >&2
    tail -20 "$work/run.log" >&2
    echo "| $module | mutmut failed (see $name.txt) | | | | | | | |" >> "$summary.new"
    cp "$work/run.log" "$OUT/$name.txt"
    continue
  }
  minutes=$(( ($(date +%s) - start + 30) / 60 ))
  (cd "$work" && mutmut export-cicd-stats > /dev/null)
  stats="$work/mutants/mutmut-cicd-stats.json"
  {
    echo "# $module, tests: ${test_paths[*]}"
    cat "$stats"
    echo
    echo "## mutants not killed"
    (cd "$work" && mutmut results) | while read -r key status; do
      key=${key%:}
      echo "### $key $status"
      (cd "$work" && mutmut show "$key" | tail -n +2)
    done
  } > "$OUT/$name.txt"
  python - "$stats" "$module" "$minutes" >> "$summary.new" <<'EOF'
import json, sys
s = json.load(open(sys.argv[1]))
counted = s["total"] - s["skipped"]
rate = (s["killed"] + s["timeout"]) / counted if counted else float("nan")
print(f"| {sys.argv[2]} | {s['total']} | {s['killed']} | {s['timeout']} | {s['survived']} | "
      f"{s['no_tests']} | {s['skipped']} | {rate:.2f} | {sys.argv[3]} |")
EOF
  tail -1 "$summary.new"
done
mv "$summary.new" "$summary"
echo "report: $OUT (summary.md, one .txt per module)"
