#!/usr/bin/env bash
# Every program the README shows (build/bin/<program> [<subcommand>] in its code blocks) exists in
# this build and answers --help, and every tools/ script it shows is executable: a command the
# README tells users to run cannot silently stop being built (canyon listen -> canyon-listen).
#   readme_commands_test.sh README.md BIN_DIR
set -euo pipefail
readme=$1
bin_dir=$2
root=$(dirname "$readme")
fail=0
checked=0
# Code-block lines only (between ``` fences).
commands=$(awk '/^```/{inside=!inside; next} inside' "$readme")
while read -r prog sub; do
  [[ -n "$prog" ]] || continue
  exe="$bin_dir/$prog"
  if [[ ! -x "$exe" ]]; then
    echo "README shows build/bin/$prog, which this build does not have ($exe)" >&2
    fail=1
    continue
  fi
  args=()
  [[ -n "$sub" && "$sub" != -* ]] && args+=("$sub")
  if ! "$exe" "${args[@]}" --help >/dev/null 2>&1; then
    echo "README shows 'build/bin/$prog ${args[*]}': '$exe ${args[*]} --help' fails" >&2
    fail=1
  fi
  checked=$((checked + 1))
done < <(grep -oE 'build/bin/[A-Za-z0-9_-]+( +[a-z][a-z-]*)?' <<<"$commands" |
         sed -E 's|build/bin/||' | sort -u)
while read -r script; do
  [[ -n "$script" ]] || continue
  if [[ ! -x "$root/$script" ]]; then
    echo "README shows $script, which is not an executable file" >&2
    fail=1
  fi
  checked=$((checked + 1))
done < <(grep -oE '(\./)?tools/[A-Za-z0-9_./-]+\.(sh|py)' <<<"$commands" | sed 's|^\./||' | sort -u)
if [[ $checked -eq 0 ]]; then
  echo "no command found in $readme: the extraction is broken" >&2
  exit 1
fi
echo "$checked README commands checked"
exit $fail
