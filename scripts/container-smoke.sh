#!/usr/bin/env bash
# The Docker demo, built and run for real with podman (these machines have no Docker engine and no
# registry): builds the image from this repository's Dockerfile on a Debian bookworm base made with
# debootstrap, then checks what a user of the demo relies on:
#   - the container runs as the non-root user 10001, answers /healthz and passes its HEALTHCHECK;
#   - it serves the operator page and plotly.js;
#   - a CSTR run started over REST (with the token the container logged) finishes, and its cycles
#     are stored in the SQLite database on the /data volume;
#   - after `podman rm -f` a new container on the same volume still has the run and its cycles;
#   - without the reference data the as_coded scenarios say what they need; with it mounted at
#     /reference they are valid;
#   - with IDOPT_SMOKE_POSTGRES_URL set, a container on that PostgreSQL database runs a CSTR run too.
# It removes every container, volume and image it made, except the base image, which it keeps as
# localhost/pybase:bookworm (and as a tarball in the cache folder) for the next run.
#
# Usage (as root, with Debian's podman, runc and debootstrap: apt-get install podman runc debootstrap):
#   scripts/container-smoke.sh
# Environment:
#   IDOPT_SMOKE_POSTGRES_URL  a PostgreSQL database for the container (postgresql+psycopg://...), reached
#                             on the host's network; the smoke leaves its tables there
#   IDOPT_REFERENCE_DIR       the reference data to mount (default ../shared/reference of the checkout)
#   IDOPT_CONTAINER_CACHE     where the base image tarball is kept (default ~/.cache/idopt-container)
#   IDOPT_SMOKE_REBUILD_BASE  1: make the base image again with debootstrap
# Exit status: 0 passed; 77 skipped because this machine cannot run containers (the reason is printed);
# anything else failed.
set -euo pipefail
shopt -s inherit_errexit
cd "$(dirname "$0")/.."
repo="$PWD"
started=$SECONDS
say() { printf '[container-smoke %4ds] %s\n' "$((SECONDS - started))" "$*" >&2; }
fail() { say "FAILED: $*"; exit 1; }
skip() { say "SKIPPED: $*"; exit 77; }

base=localhost/pybase:bookworm
cache="${IDOPT_CONTAINER_CACHE:-$HOME/.cache/idopt-container}"
reference="${IDOPT_REFERENCE_DIR:-$repo/../shared/reference}"
tag="localhost/idopt-smoke:$$"
volume="idopt-smoke-$$"
containers=()

# This machine's podman needs runc (crun fails on its cgroup setup) and cgroupfs (no systemd).
runtime=/usr/sbin/runc
pm() { podman --runtime "$runtime" --cgroup-manager=cgroupfs "$@"; }
# podman schedules health checks with systemd timers, and says so on every run and rm where there
# is no systemd; the smoke runs the image's HEALTHCHECK itself (`podman healthcheck run`).
pm_timers() { pm "$@" 2> >(grep -v 'unable to get systemd connection' >&2); }
# The default limits of a container are not permitted here.
limits=(--ulimit nofile=1024:1024 --ulimit nproc=1024:1024)

for tool in podman debootstrap python3; do
  command -v "$tool" >/dev/null || fail "$tool is not installed (apt-get install -y podman runc debootstrap)"
done
[ -x "$runtime" ] || fail "$runtime is not installed (apt-get install -y runc)"
[ "$(id -u)" = 0 ] || skip "needs root: podman builds here as root, with runc and cgroupfs"

cleanup() {
  local c
  for c in "${containers[@]}"; do pm rm -f -v "$c" >/dev/null 2>&1 || true; done
  pm volume rm -f "$volume" >/dev/null 2>&1 || true
  pm rmi -f "$tag" >/dev/null 2>&1 || true
}
trap cleanup EXIT

# --- the base image: Debian's Python from Debian's packages ---------------------------------------
if [ "${IDOPT_SMOKE_REBUILD_BASE:-0}" = 1 ]; then
  pm rmi -f "$base" >/dev/null 2>&1 || true
  rm -f "$cache/pybase-bookworm.tar"
fi
if pm image exists "$base"; then
  say "base image $base: present"
elif [ -s "$cache/pybase-bookworm.tar" ]; then
  say "base image $base: importing $cache/pybase-bookworm.tar"
  pm import --quiet "$cache/pybase-bookworm.tar" "$base" >/dev/null
else
  say "base image $base: debootstrap of Debian bookworm (minbase + python3, pip, ca-certificates)"
  rootfs="$(mktemp -d /tmp/idopt-pybase.XXXXXX)"
  if ! debootstrap --variant=minbase --include=python3,python3-pip,python-is-python3,ca-certificates \
      bookworm "$rootfs" >"$rootfs.log" 2>&1; then
    tail -n 20 "$rootfs.log"; rm -rf "$rootfs" "$rootfs.log"; fail "debootstrap failed"
  fi
  # pip may install into this Python (the Dockerfile uses a virtualenv anyway); apt's downloads go.
  rm -rf "$rootfs"/usr/lib/python3.*/EXTERNALLY-MANAGED "$rootfs"/var/cache/apt/archives/*.deb \
    "$rootfs"/var/lib/apt/lists/* "$rootfs.log"
  mkdir -p "$cache"
  tar -C "$rootfs" -c . >"$cache/pybase-bookworm.tar.part"
  mv "$cache/pybase-bookworm.tar.part" "$cache/pybase-bookworm.tar"
  rm -rf "$rootfs"
  pm import --quiet "$cache/pybase-bookworm.tar" "$base" >/dev/null
  say "base image $base: made (tarball kept in $cache)"
fi
if ! probe="$(pm run --rm --network host "${limits[@]}" "$base" python3 -c 'print("ok")' 2>&1)" \
    || [ "$probe" != ok ]; then
  skip "this machine cannot run containers: podman run of $base said: $probe"
fi

# --- the image, from the repository's Dockerfile ---------------------------------------------------
# The host's CA bundle lets pip inside the build reach the package index exactly as pip outside does.
say "building $tag from $repo/Dockerfile (BASE_IMAGE=$base)"
build_started=$SECONDS
build_log="$(mktemp /tmp/idopt-smoke-build.XXXXXX)"
if ! pm build --layers=false --format docker --network host --build-arg "BASE_IMAGE=$base" \
    -v /etc/ssl/certs:/etc/ssl/certs:ro --env PIP_CERT=/etc/ssl/certs/ca-certificates.crt \
    -t "$tag" -f Dockerfile . >"$build_log" 2>&1; then
  tail -n 40 "$build_log" >&2; rm -f "$build_log"; fail "podman build failed"
fi
rm -f "$build_log"
size="$(pm image inspect --format '{{.Size}}' "$tag")"
say "built in $((SECONDS - build_started)) s; image size $((size / 1000000)) MB"

# --- helpers ---------------------------------------------------------------------------------------
free_port() { python3 -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])'; }

# http METHOD URL [BODY]: the response body; fails on a status other than 2xx
http() {
  python3 - "$@" <<'PY'
import sys, urllib.request, urllib.error
method, url, body = sys.argv[1], sys.argv[2], (sys.argv[3] if len(sys.argv) > 3 else None)
req = urllib.request.Request(url, method=method, data=body.encode() if body is not None else None)
if body is not None:
    req.add_header("content-type", "application/json")
import os
if os.environ.get("TOKEN"):
    req.add_header("authorization", "Bearer " + os.environ["TOKEN"])
try:
    with urllib.request.urlopen(req, timeout=30) as r:
        sys.stdout.write(r.read().decode())
except urllib.error.HTTPError as e:
    sys.exit(f"{method} {url}: HTTP {e.code}: {e.read().decode()[:500]}")
PY
}
json() { python3 -c "import json, sys; d = json.load(sys.stdin); print($1)"; }  # json EXPR: print EXPR of stdin's d

# start NAME PORT [podman run options...]: a detached container of the image; waits for /healthz
start() {
  local name="$1" port="$2"; shift 2
  containers+=("$name")
  pm_timers run -d --name "$name" --network host "${limits[@]}" -e "IDOPT_PORT=$port" "$@" "$tag" >/dev/null
  local deadline=$((SECONDS + 120))
  until http GET "http://127.0.0.1:$port/healthz" >/dev/null 2>&1; do
    if [ "$(pm inspect --format '{{.State.Running}}' "$name")" != true ]; then
      pm logs "$name" | tail -n 30; fail "container $name exited before answering /healthz"
    fi
    [ $SECONDS -lt $deadline ] || { pm logs "$name" | tail -n 30; fail "$name: no /healthz within 120 s"; }
    sleep 0.5
  done
  say "$name answers /healthz on port $port"
}

# token NAME: the engineer token the container generated and logged (no IDOPT_TOKENS given)
token() {  # the bootstrap token's URL is in a file the service names in its log (never the token itself)
  local path t
  path="$(pm logs "$1" 2>&1 | grep -o 'its URL is in [^ ]*' | tail -n 1 | cut -d' ' -f5 || true)"
  [ -n "$path" ] || path=/data/bootstrap-token  # a later server on the same volume: the first one's file
  t="$(pm exec "$1" cat "$path" 2>/dev/null | grep -o '#token=[A-Za-z0-9_-]*' | tail -n 1 | cut -d= -f2 || true)"
  [ -n "$t" ] || { pm logs "$1" | tail -n 20; fail "$1 wrote no token URL (looked in $path)"; }
  if pm logs "$1" 2>&1 | grep -qF "$t"; then fail "$1 logged its token"; fi
  echo "$t"
}

# finished_run PORT SCENARIO ALGORITHM: start a run over REST, wait (bounded) for it to finish; prints its id
finished_run() {
  local port="$1" id status deadline=$((SECONDS + 300))
  id="$(http POST "http://127.0.0.1:$port/api/runs" \
    "{\"scenario\": \"$2\", \"algorithm\": \"$3\", \"seed\": 1, \"as_fast_as_possible\": true, \"start\": true}" \
    | json 'd["id"]')"
  while :; do
    status="$(http GET "http://127.0.0.1:$port/api/runs/$id" | json 'd["status"]')"
    [ "$status" = finished ] && break
    case "$status" in created|running) ;; *) fail "run $id ended $status" ;; esac
    [ $SECONDS -lt $deadline ] || fail "run $id not finished within 300 s (status $status)"
    sleep 1
  done
  echo "$id"
}

# --- 1: the demo on its SQLite volume --------------------------------------------------------------
port="$(free_port)"
first="idopt-smoke-$$-a"
start "$first" "$port" -v "$volume:/data"
uid="$(pm exec "$first" python -c 'import os; print(os.stat("/proc/1").st_uid)')"
[ "$uid" = 10001 ] || fail "the service runs as uid $uid, not 10001"
say "the service runs as uid $uid"
pm healthcheck run "$first" >/dev/null || fail "the image's HEALTHCHECK failed"
say "the image's HEALTHCHECK passes"

export TOKEN
TOKEN="$(token "$first")"
base_url="http://127.0.0.1:$port"
( TOKEN='' http GET "$base_url/api/runs" >/dev/null 2>&1 ) && fail "the API answered without the token"
http GET "$base_url/" | grep -q '<title>idopt · operator console</title>' || fail "the page's HTML is not served"
plotly_bytes="$(http GET "$base_url/vendor/plotly.min.js" | wc -c)"
[ "$plotly_bytes" -gt 1000000 ] || fail "plotly.js is not served ($plotly_bytes bytes)"
say "the page and plotly.js ($plotly_bytes bytes) are served; the API needs the logged token"

scenarios="$(http GET "$base_url/api/scenarios")"
echo "$scenarios" | python3 -c '
import json, sys
by_name = {s["name"]: s for s in json.load(sys.stdin)}
assert by_name["cstr_paper"]["valid"], by_name["cstr_paper"]
coded = by_name["cstr_as_coded"]
assert not coded["valid"] and coded["case"] == "cstr" and coded["method"] == "as_coded", coded
assert any("needs the reference data" in p and "IDOPT_REFERENCE_DIR" in p for p in coded["problems"]), coded
print(coded["problems"][0])' | sed 's/^/    without the reference data, cstr_as_coded says: /' || fail "the scenario list"

run="$(finished_run "$port" cstr_paper jsdr)"
cycles="$(http GET "$base_url/api/runs/$run/cycles" | json 'len(d)')"
[ "$cycles" = 50 ] || fail "run $run has $cycles cycles, not 50"
say "CSTR JSDR run $run finished over REST with $cycles cycles"
mountpoint="$(pm volume inspect --format '{{.Mountpoint}}' "$volume")"
stored="$(python3 - "$mountpoint/idopt.sqlite3" "$run" <<'PY'
import sqlite3, sys
with sqlite3.connect(f"file:{sys.argv[1]}?mode=ro", uri=True) as db:
    print(db.execute("SELECT count(*) FROM cycles WHERE run_id = ?", (int(sys.argv[2]),)).fetchone()[0])
PY
)"
[ "$stored" = 50 ] || fail "the /data volume holds $stored cycles of run $run"
say "the /data volume ($mountpoint) holds its $stored cycles"

# --- 2: a new container on the same volume, with the reference data mounted -------------------------
pm_timers rm -f -v "$first" >/dev/null
say "removed $first (podman rm -f)"
second="idopt-smoke-$$-b"
reference_args=()
if [ -d "$reference/runs" ]; then
  reference_args=(-v "$(cd "$reference" && pwd):/reference:ro")
else
  say "no reference data at $reference: the as_coded scenarios are not checked with it"
fi
start "$second" "$port" -v "$volume:/data" "${reference_args[@]}"
TOKEN="$(token "$second")"
again="$(http GET "$base_url/api/runs/$run" | json 'd["status"], d["cycles"], sep=" "')"
[ "$again" = "finished 50" ] || fail "after the restart run $run is: $again"
[ "$(http GET "$base_url/api/runs/$run/cycles" | json 'len(d)')" = 50 ] || fail "cycles lost in the restart"
say "the new container has run $run, finished, with its 50 cycles"
if [ ${#reference_args[@]} -gt 0 ]; then
  http GET "$base_url/api/scenarios" | python3 -c '
import json, sys
by_name = {s["name"]: s for s in json.load(sys.stdin)}
bad = [n for n in ("cstr_as_coded", "subsea_as_coded") if not by_name[n]["valid"]]
assert not bad, [by_name[n]["problems"] for n in bad]' || fail "with /reference mounted the as_coded scenarios are not valid"
  coded="$(finished_run "$port" cstr_as_coded baseline)"
  say "with the reference data at /reference, cstr_as_coded is valid and its run $coded finished"
fi
pm_timers rm -f -v "$second" >/dev/null

# --- 3: an external PostgreSQL ---------------------------------------------------------------------
if [ -n "${IDOPT_SMOKE_POSTGRES_URL:-}" ]; then
  third="idopt-smoke-$$-c"
  start "$third" "$port" -e "IDOPT_DATABASE_URL=$IDOPT_SMOKE_POSTGRES_URL"
  TOKEN="$(token "$third")"
  ready="$(http GET "$base_url/readyz" | json 'd["database"]')"
  [ "$ready" = ok ] || fail "/readyz says the database is $ready"
  pg_run="$(finished_run "$port" cstr_paper baseline)"
  [ "$(http GET "$base_url/api/runs/$pg_run/cycles" | json 'len(d)')" = 50 ] || fail "run $pg_run lacks cycles"
  pm exec "$third" test ! -e /data/idopt.sqlite3 || fail "the container wrote SQLite instead of PostgreSQL"
  say "on PostgreSQL ($(sed -E 's#//[^@]*@#//***@#' <<<"$IDOPT_SMOKE_POSTGRES_URL")): run $pg_run finished with 50 cycles"
else
  say "IDOPT_SMOKE_POSTGRES_URL is not set: the PostgreSQL check is not run"
fi

say "PASSED (image $((size / 1000000)) MB)"
