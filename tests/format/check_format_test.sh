#!/usr/bin/env bash
# scripts/check-format.sh on a small tree: a formatted file passes; a line over 100 columns and
# a misplaced brace each fail, naming the file and the command that fixes it.
# Usage: tests/format/check_format_test.sh SOURCE_DIR
set -euo pipefail
SOURCE=${1:?usage: check_format_test.sh SOURCE_DIR}
CHECK=$SOURCE/scripts/check-format.sh
TREE=$(mktemp -d)
trap 'rm -rf "$TREE"' EXIT
fail() {
  echo "FAIL: $1" >&2
  exit 1
}
cp "$SOURCE/.clang-format" "$TREE/"
mkdir -p "$TREE/core"
printf 'int add(int a, int b) {\n  return a + b;\n}\n' >"$TREE/core/good.cpp"
bash "$CHECK" "$TREE" >"$TREE/out" 2>&1 || { cat "$TREE/out"; fail "a formatted file is refused"; }
grep -q "check-format: 1 files formatted" "$TREE/out" || fail "the count of checked files is missing"

printf 'int long_one() { return %s; }\n' "$(printf '1 + %.0s' {1..40})1" >"$TREE/core/long.cpp"
printf 'int brace()\n{\n  return 0;\n}\n' >"$TREE/core/brace.cpp"
if bash "$CHECK" "$TREE" >"$TREE/out" 2>&1; then fail "unformatted files pass"; fi
grep -q "^core/long.cpp: not formatted (clang-format -i core/long.cpp):" "$TREE/out" ||
  { cat "$TREE/out"; fail "the long line is not reported"; }
grep -q "^core/brace.cpp: not formatted" "$TREE/out" || fail "the brace is not reported"
grep -q "^core/good.cpp" "$TREE/out" && fail "the formatted file is reported"
grep -q "check-format: 2 of 3 files are not formatted" "$TREE/out" || fail "the summary is missing"
echo "check-format reports: ok"
