#!/usr/bin/env bash
# Check the systemd units with `systemd-analyze verify` (syntax, directives, dependencies, that
# every ExecStart binary exists). The units name the installed paths (/opt/henre/bin,
# /etc/henre); the check points them at the built binaries and the bench deployment instead.
# Usage: deploy/verify-units.sh [BIN_DIR]   (default: target/debug; run `cargo build --bins` first)
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
bin=$(cd "${1:-$root/target/debug}" && pwd)
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
for f in "$root"/deploy/systemd/*.service "$root"/deploy/systemd/*.target; do
  sed -e "s|/opt/henre/bin/|$bin/|g" -e "s|/etc/henre/deployment.toml|$root/deploy/bench.toml|g" \
      -e "s|file:///opt/henre/docs/|file://$root/docs/|g" "$f" > "$tmp/$(basename "$f")"
done
cd "$tmp"
status=0
out=$(SYSTEMD_LOG_LEVEL=warning systemd-analyze verify --man=no ./*.service ./*.target 2>&1) || status=$?
# Lines about our own units are failures; others (the host's units) are noise.
ours=$(printf '%s\n' "$out" | grep -E "henre" || true)
if [ "$status" -ne 0 ] || [ -n "$ours" ]; then
  printf '%s\n' "$out"
  echo "systemd-analyze verify: FAILED" >&2
  exit 1
fi
echo "systemd-analyze verify: $(ls ./*.service ./*.target | wc -l) units OK"
