#!/usr/bin/env bash
# Fails (and names the files) when a C++ source of the repository differs from what
# clang-format makes of it with the repository's .clang-format. Fix with:
#   scripts/check-format.sh --fix
# Run by the test suite (FormattingTest in tests/CMakeLists.txt).
set -euo pipefail
cd "$(dirname "$0")/.."
clang_format="${CLANG_FORMAT:-clang-format}"
if git rev-parse --is-inside-work-tree >/dev/null 2>&1; then
  mapfile -t files < <(git ls-files '*.cc' '*.h')
else
  mapfile -t files < <(find core server client tools tests fuzz proto -name '*.cc' -o -name '*.h' | sort)
fi
if [ "${1:-}" = "--fix" ]; then
  "$clang_format" -i "${files[@]}"
  exit 0
fi
unformatted=()
for file in "${files[@]}"; do
  if ! "$clang_format" --dry-run --Werror "$file" >/dev/null 2>&1; then unformatted+=("$file"); fi
done
if [ "${#unformatted[@]}" -gt 0 ]; then
  echo "not formatted by $clang_format (.clang-format): ${unformatted[*]}"
  echo "fix: scripts/check-format.sh --fix"
  exit 1
fi
echo "${#files[@]} files formatted"
