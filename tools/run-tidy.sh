#!/usr/bin/env bash
# clang-tidy (checks in .clang-tidy) over the product's sources; fails on any warning.
#   tools/run-tidy.sh                 every .cc in core drivers daemon tools config (~40 min of
#                                     one core: not part of CI, run it before a release)
#   tools/run-tidy.sh --since REV     the .cc files changed since REV, and those including a
#                                     changed header of the same folder
#   tools/run-tidy.sh FILE...         those files
set -euo pipefail
cd "$(dirname "$0")/.."
build_dir=${CANYON_BUILD_DIR:-build}
if [[ ! -f $build_dir/compile_commands.json ]]; then
  cmake -S . -B "$build_dir" -G Ninja -DCMAKE_BUILD_TYPE=Release -DCMAKE_EXPORT_COMPILE_COMMANDS=ON
fi
tidy=$(command -v clang-tidy-14 || command -v clang-tidy)
files=()
if [[ $# -ge 2 && $1 == --since ]]; then
  mapfile -t changed < <(git diff --name-only "$2" -- core drivers daemon tools config)
  for f in "${changed[@]}"; do
    [[ -f $f ]] || continue
    case $f in
      *.cc) files+=("$f") ;;
      *.h) mapfile -t users < <(grep -l "#include \"$f\"" "$(dirname "$f")"/*.cc 2>/dev/null || true)
           files+=("${users[@]}") ;;
    esac
  done
elif [[ $# -ge 1 ]]; then
  files=("$@")
else
  mapfile -t files < <(git ls-files 'core/*.cc' 'drivers/*.cc' 'daemon/*.cc' 'tools/*.cc' 'config/*.cc')
fi
if [[ ${#files[@]} -eq 0 ]]; then
  echo "run-tidy: no files"
  exit 0
fi
mapfile -t files < <(printf '%s\n' "${files[@]}" | sort -u)
log=$(mktemp)
db=$(mktemp -d)
trap 'rm -rf "$log" "$db"' EXIT
# The tests' GCC precompiled header is no PCH to clang: tidy reads the sources without it (each
# includes what it uses).
sed -E 's# -Winvalid-pch -include [^ ]*cmake_pch\.hxx##g' "$build_dir/compile_commands.json" \
  >"$db/compile_commands.json"
# Findings in generated headers under the build folder (idlc's canyon_types.h) are not ours.
generated="^$(cd "$build_dir" && pwd)/"
printf '%s\n' "${files[@]}" | xargs -P "$(nproc)" -n 1 "$tidy" -p "$db" --quiet 2>/dev/null \
  | grep -E 'warning:|error:' | grep -v "$generated" | sort -u | tee "$log" || true
n=$(wc -l <"$log")
echo "run-tidy: ${#files[@]} files, $n findings"
[[ $n -eq 0 ]]
