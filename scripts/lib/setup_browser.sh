#!/usr/bin/env bash
# What the real-browser test (tests/live) needs: Debian's chromium, and the npm packages of
# tests/live/web installed exactly as its package-lock.json pins them (node_modules is not in git).
# Idempotent and quick when everything is present; run as root for the apt step (CI and the
# developer machines are root). Called by scripts/setup.
set -euo pipefail
REPO="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
WEB="$REPO/tests/live/web"
log() { printf '[setup-browser] %s\n' "$*" >&2; }

# 1. Chromium (Debian's package: no browser download by any npm package) and a font for the page
if [ ! -x /usr/bin/chromium ] || ! fc-list 2>/dev/null | grep -qi dejavu; then
    if [ "$(id -u)" != 0 ]; then
        log "need root to apt-get install chromium fonts-dejavu-core"; exit 1
    fi
    log "installing chromium (Debian)"
    export DEBIAN_FRONTEND=noninteractive
    apt-get install -y -qq --no-install-recommends chromium fonts-dejavu-core >/dev/null 2>&1 || {
        apt-get update -qq
        apt-get install -y -qq --no-install-recommends chromium fonts-dejavu-core >/dev/null
    }
fi

# 2. Node.js >= 20 (playwright-core's minimum) with npm
if ! command -v node >/dev/null || ! command -v npm >/dev/null; then
    log "need node (>= 20) and npm on PATH"; exit 1
fi
node_major=$(node -p 'process.versions.node.split(".")[0]')
if [ "$node_major" -lt 20 ]; then
    log "node $(node --version) is too old: playwright-core needs >= 20"; exit 1
fi

# 3. the npm packages, from the lock file (reinstalled when it changes)
lock_hash=$(sha256sum "$WEB/package-lock.json" | cut -c1-16)
if [ "$(cat "$WEB/node_modules/.lock-stamp" 2>/dev/null)" != "$lock_hash" ]; then
    log "installing the npm packages of tests/live/web (npm ci)"
    (cd "$WEB" && npm ci --no-audit --no-fund --loglevel=error >/dev/null)
    # esbuild's binary comes in its platform package (@esbuild/linux-x64): check that it runs
    "$WEB/node_modules/.bin/esbuild" --version >/dev/null
    echo "$lock_hash" > "$WEB/node_modules/.lock-stamp"
fi
log "ready: $(/usr/bin/chromium --version 2>/dev/null | head -1), node $(node --version)"
