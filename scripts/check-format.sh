#!/usr/bin/env bash
# Every C++ file of a source tree is formatted as its .clang-format says (100 columns, Google
# base). Prints each file that is not, with clang-format's first complaints, and the command
# that formats it; exits 1 then.
# Usage: scripts/check-format.sh [SOURCE_DIR]   (default: the tree this script is in)
set -euo pipefail
ROOT=${1:-$(cd "$(dirname "$0")/.." && pwd)}
command -v clang-format >/dev/null || {
  echo "check-format: clang-format is not installed (scripts/install-deps.sh installs it)" >&2
  exit 2
}
cd "$ROOT"
[[ -f .clang-format ]] || { echo "check-format: no .clang-format in $ROOT" >&2; exit 2; }
mapfile -t files < <(find . \( -path './build*' -o -path './node_modules' -o -path './.git' \) -prune \
  -o -type f \( -name '*.cpp' -o -name '*.hpp' -o -name '*.h' -o -name '*.cc' \) -print | sort)
# One clang-format per 40 files, two at a time (a process per file took 22 s on this tree);
# only when a batch fails is each of its files checked alone, for the report below.
check_batch() { clang-format --dry-run --Werror "$@" >/dev/null 2>&1; }
export -f check_batch
if printf '%s\0' "${files[@]}" | xargs -0 -n 40 -P 2 bash -c 'check_batch "$@"' _; then
  echo "check-format: ${#files[@]} files formatted"
  exit 0
fi
bad=0
for file in "${files[@]}"; do
  if ! report=$(clang-format --dry-run --Werror "$file" 2>&1); then
    echo "${file#./}: not formatted (clang-format -i ${file#./}):"
    printf '%s\n' "$report" | head -n 6
    bad=$((bad + 1))
  fi
done
if ((bad > 0)); then
  echo "check-format: $bad of ${#files[@]} files are not formatted; run: clang-format -i FILE" >&2
  exit 1
fi
echo "check-format: clang-format failed on a batch, yet on no file alone" >&2
exit 2
