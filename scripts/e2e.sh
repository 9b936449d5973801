#!/usr/bin/env bash
# Browser end-to-end test of `hpa serve`: installs what a fresh machine lacks (Debian's chromium
# and nodejs/npm, the npm packages locked in web/package-lock.json), builds the binary, starts it on a free
# loopback port, drives the page in headless chromium (web/e2e/e2e.mjs) and saves a screenshot
# (target/e2e/screenshot.png). The server is stopped on every exit path.
#   HPA_PROFILE=debug scripts/e2e.sh                        a debug build (default: release)
#   HPA_SCREENSHOT=docs/screenshot.png scripts/e2e.sh       refresh the README's screenshot
set -euo pipefail
cd "$(dirname "$0")/.."
start=$(date +%s)
profile="${HPA_PROFILE:-release}"

# Debian packages a fresh machine may lack: chromium (the browser) and node/npm (the test runner).
missing=()
[ -x /usr/bin/chromium ] || missing+=(chromium)
command -v node >/dev/null 2>&1 || missing+=(nodejs)
command -v npm >/dev/null 2>&1 || missing+=(npm)
if [ ${#missing[@]} -gt 0 ]; then
  echo "== installing Debian's ${missing[*]}"
  sudo=""
  if [ "$(id -u)" -ne 0 ]; then sudo="sudo"; fi
  t=$(date +%s)
  $sudo apt-get update
  $sudo env DEBIAN_FRONTEND=noninteractive apt-get install -y "${missing[@]}"
  echo "   ${missing[*]} installed in $(( $(date +%s) - t )) s"
fi
chromium --version 2>/dev/null || true

echo "== npm ci (web/)"
t=$(date +%s)
(cd web && npm ci --no-audit --no-fund)
echo "   npm ci in $(( $(date +%s) - t )) s"
node web/scripts/vendor.mjs --check

echo "== build hpa ($profile)"
t=$(date +%s)
if [ "$profile" = release ]; then
  cargo build --locked --release -p hpa
else
  cargo build --locked -p hpa
fi
echo "   built in $(( $(date +%s) - t )) s"
bin="target/$profile/hpa"

log=$(mktemp)
"$bin" serve --port 0 --bind 127.0.0.1 >"$log" 2>&1 &
pid=$!
cleanup() {
  kill "$pid" 2>/dev/null || true
  wait "$pid" 2>/dev/null || true
  rm -f "$log"
}
trap cleanup EXIT

url=""
for _ in $(seq 1 100); do
  url=$(grep -o 'http://127\.0\.0\.1:[0-9]*/' "$log" || true)
  [ -n "$url" ] && break
  if ! kill -0 "$pid" 2>/dev/null; then
    echo "hpa serve exited early:"; cat "$log"; exit 1
  fi
  sleep 0.1
done
if [ -z "$url" ]; then
  echo "hpa serve did not print its address:"; cat "$log"; exit 1
fi
echo "== e2e against $url"
shot="${HPA_SCREENSHOT:-target/e2e/screenshot.png}"
mkdir -p "$(dirname "$shot")"
echo "   set-up (installs, build, server start) took $(( $(date +%s) - start )) s"
HPA_URL="$url" node web/e2e/e2e.mjs "$shot"
