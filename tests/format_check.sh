#!/usr/bin/env bash
# Every C++ source and header of the project is in the house format (.clang-format at the top):
# `clang-format --dry-run -Werror` over engine/, models/, server/ and tests/. To fix what it names:
#   clang-format -i $(git ls-files '*.h' '*.cc')
# Skips (77) when clang-format is not installed; docker/install-deps.sh installs it, so CI runs it.
set -euo pipefail
root="${1:?usage: format_check.sh PROJECT_SOURCE_DIR}"
cd "$root"
if ! command -v clang-format >/dev/null; then
  echo "format_check: clang-format is not installed (Debian package clang-format); skipping"
  exit 77
fi
mapfile -t files < <(find engine models server tests -type f \( -name '*.h' -o -name '*.cc' \) \
                       -not -path '*/build/*' | sort)
echo "format_check: $(clang-format --version | head -1), ${#files[@]} files"
if ! clang-format --dry-run -Werror "${files[@]}"; then
  echo "format_check: the files above are not in the house format (.clang-format);" \
       "run clang-format -i on them" >&2
  exit 1
fi
