#!/usr/bin/env bash
# Applies clang-format (../.clang-format) to every .h and .cc file of the project: the files git
# tracks or would track, so build directories are left alone.
#
# Usage: scripts/format.sh [--check] [FILE...]
#   --check  change nothing; list the files that are not formatted and exit 1 if there are any
# Environment: CLANG_FORMAT (default clang-format; Debian package clang-format).
set -euo pipefail

script="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)/$(basename "${BASH_SOURCE[0]}")"
caller_dir=${PWD}
cd "$(dirname "${script}")/.."

clang_format=${CLANG_FORMAT:-clang-format}
check=no
files=()
while (($# > 0)); do
  case "$1" in
    --check) check=yes ;;
    -h|--help) sed -n '2,/^set -euo/{/^set -euo/d;s/^# \{0,1\}//;p}' "${script}"; exit 0 ;;
    -*) echo "format.sh: unknown option '$1' (see --help)" >&2; exit 2 ;;
    /*) files+=("$1") ;;
    *) files+=("${caller_dir}/$1") ;;
  esac
  shift
done

if ! command -v "${clang_format}" >/dev/null; then
  echo "format.sh: ${clang_format} not found; install it with: apt-get install clang-format" >&2
  exit 1
fi

if ((${#files[@]} == 0)); then
  if git rev-parse --is-inside-work-tree >/dev/null 2>&1; then
    mapfile -t files < <(git ls-files --cached --others --exclude-standard -- '*.h' '*.cc' |
      while read -r f; do [[ -f "$f" ]] && echo "$f"; done)
  else
    mapfile -t files < <(find . -path './build*' -prune -o -type f \( -name '*.h' -o -name '*.cc' \) \
      -print | sed 's|^\./||' | sort)
  fi
fi
if ((${#files[@]} == 0)); then
  echo "format.sh: no .h/.cc files" >&2
  exit 0
fi

if [[ "${check}" == yes ]]; then
  bad=()
  for f in "${files[@]}"; do
    if ! "${clang_format}" --style=file --dry-run --Werror "$f" >/dev/null 2>&1; then
      bad+=("$f")
    fi
  done
  if ((${#bad[@]} > 0)); then
    printf 'format.sh: not formatted: %s\n' "${bad[@]}" >&2
    exit 1
  fi
  echo "format.sh: ${#files[@]} files are formatted"
else
  "${clang_format}" --style=file -i "${files[@]}"
  echo "format.sh: formatted ${#files[@]} files"
fi
