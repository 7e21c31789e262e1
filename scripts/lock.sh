#!/usr/bin/env bash
# The image's lock files, from pyproject.toml: every package at an exact version with its hashes.
#   scripts/lock.sh            refresh requirements.lock and requirements-build.lock after a change
#                              of pyproject.toml (keeps every pin that still fits; commit both files)
#   scripts/lock.sh --upgrade  re-resolve every pin to the newest release that fits
#   scripts/lock.sh --check    exit 1 if pyproject.toml and the lock files disagree (CI runs this)
# requirements.lock: the service and its PostgreSQL driver (pyproject's dependencies + the
# `postgres` extra); requirements-build.lock: the build backend that packages idopt's own source.
# Both are resolved for CPython 3.11 on Linux, the image's Python, by uv (pinned in the dev extra).
set -euo pipefail
cd "$(dirname "$0")/.."
mode="${1:-}"
uv_version="$(sed -n 's/.*"uv==\([0-9.]*\)".*/\1/p' pyproject.toml)"
if ! command -v uv >/dev/null 2>&1 || [ "$(uv --version | cut -d' ' -f2)" != "$uv_version" ]; then
  echo "scripts/lock.sh needs uv $uv_version (python -m pip install -e '.[dev]')" >&2
  exit 2
fi

compile() {  # compile OUT [uv pip compile arguments...]: resolve into OUT, preferring the pins in OUT
  local out="$1"; shift
  uv pip compile --quiet --generate-hashes --python-version 3.11 --python-platform linux \
    --custom-compile-command "scripts/lock.sh" --output-file "$out" "$@"
}
build_requires() {  # [build-system] requires of pyproject.toml, one a line
  python3 -c 'import tomllib; print("\n".join(tomllib.load(open("pyproject.toml", "rb"))["build-system"]["requires"]))'
}
lock_all() {  # lock_all DIR [extra arguments]
  compile "$1/requirements.lock" pyproject.toml --extra postgres "${@:2}"
  build_requires | compile "$1/requirements-build.lock" - "${@:2}"
}
pins() { grep -E '^[A-Za-z0-9]' "$1" | sed 's/ *\\$//'; }  # the name==version lines

case "$mode" in
  "") lock_all . ;;
  --upgrade) lock_all . --upgrade ;;
  --check)
    tmp="$(mktemp -d)"; trap 'rm -rf "$tmp"' EXIT
    for f in requirements.lock requirements-build.lock; do [ -f "$f" ] && cp "$f" "$tmp/"; done
    lock_all "$tmp"
    stale=0
    for f in requirements.lock requirements-build.lock; do
      if [ ! -f "$f" ] || ! diff -u <(pins "$f" 2>/dev/null) <(pins "$tmp/$f") >"$tmp/$f.diff"; then
        echo "$f does not match pyproject.toml (the lines it would change):" >&2
        sed -n '3,60p' "$tmp/$f.diff" >&2
        stale=1
      fi
    done
    if [ "$stale" = 1 ]; then
      echo "The image's lock is stale: run scripts/lock.sh and commit requirements.lock and requirements-build.lock." >&2
      exit 1
    fi
    echo "requirements.lock and requirements-build.lock match pyproject.toml"
    ;;
  *) echo "usage: scripts/lock.sh [--upgrade|--check]" >&2; exit 2 ;;
esac
