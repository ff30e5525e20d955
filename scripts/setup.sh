#!/usr/bin/env bash
# One-step set-up for hl-tasks on a fresh machine (idempotent; a second run takes seconds).
#   1. creates .venv with Python 3.11 and installs the package with its [dev], [cluster] (Ray) and [pandagym]
#      (panda-gym, the behaviour-cloning study's simulator) extras;
#   2. makes sure SAPIEN finds a Vulkan render device. On Debian 12 as root with none, it installs
#      Mesa >= 24.3 (lavapipe) from bookworm-backports, reusing the URIs of the machine's own Debian
#      source; elsewhere it stops and says what to install.
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT="$(pwd)"
VENV="$ROOT/.venv"
PY="${PYTHON:-python3.11}"
command -v "$PY" >/dev/null 2>&1 || PY=python3

log() { printf '[setup] %s\n' "$*"; }
die() { printf '[setup] ERROR: %s\n' "$*" >&2; exit 1; }

"$PY" - <<'PYEOF' || die "Python 3.11 is required (found $("$PY" --version 2>&1)). Install python3.11 and python3.11-venv, or set PYTHON=/path/to/python3.11."
import sys
sys.exit(0 if sys.version_info[:2] == (3, 11) else 1)
PYEOF

# ---------------------------------------------------------------- 1. virtual environment + package
if [ ! -x "$VENV/bin/python" ]; then
    log "creating $VENV"
    "$PY" -m venv "$VENV"
fi
STAMP="$VENV/.hl_tasks_installed"
WANT="$(cat pyproject.toml | sha256sum | cut -d' ' -f1)"
if [ ! -f "$STAMP" ] || [ "$(cat "$STAMP")" != "$WANT" ]; then
    log "installing hl-tasks[dev,cluster,pandagym] into $VENV (first run: a few minutes)"
    "$VENV/bin/python" -m pip install -q --upgrade "pip>=23" >/dev/null
    "$VENV/bin/python" -m pip install -q -e ".[dev,cluster,pandagym]"
    echo "$WANT" > "$STAMP"
else
    log "package already installed ($VENV)"
fi

# ---------------------------------------------------------------- 2. render device
render_ok() {
    "$VENV/bin/python" - >/dev/null 2>&1 <<'PYEOF'
import sapien.render
sapien.render.RenderSystem()  # raises "failed to find a rendering device" without Vulkan support
PYEOF
}

if render_ok; then
    log "SAPIEN render device: ok"
else
    IS_DEBIAN12=0
    if [ -r /etc/os-release ] && . /etc/os-release && [ "${ID:-}" = debian ] && [ "${VERSION_ID:-}" = 12 ]; then
        IS_DEBIAN12=1
    fi
    if [ "$IS_DEBIAN12" = 1 ] && [ "$(id -u)" = 0 ]; then
        SRC=/etc/apt/sources.list.d/debian.sources
        BP=/etc/apt/sources.list.d/hl-tasks-bookworm-backports.sources
        if [ ! -f "$BP" ]; then
            [ -r "$SRC" ] || die "no $SRC to read the Debian mirror from; add bookworm-backports to apt by hand."
            # The first stanza of debian.sources whose Suites list 'bookworm' is the main Debian entry.
            URIS="$(awk 'BEGIN{RS="";FS="\n"} /Suites:[^\n]*bookworm( |$|\n)/ {for(i=1;i<=NF;i++) if ($i ~ /^URIs:/) {print $i; exit}}' "$SRC")"
            SIGNED="$(awk 'BEGIN{RS="";FS="\n"} /Suites:[^\n]*bookworm( |$|\n)/ {for(i=1;i<=NF;i++) if ($i ~ /^Signed-By:/) {print $i; exit}}' "$SRC")"
            [ -n "$URIS" ] || die "could not read URIs: from $SRC"
            log "adding bookworm-backports ($URIS) as $BP"
            printf 'Types: deb\n%s\nSuites: bookworm-backports\nComponents: main\n%s\n' "$URIS" "$SIGNED" > "$BP"
        fi
        log "installing Mesa (lavapipe Vulkan) from bookworm-backports"
        export DEBIAN_FRONTEND=noninteractive
        apt-get update -qq
        apt-get install -y -qq libvulkan1 libegl1 libgl1 >/dev/null
        apt-get install -y -qq -t bookworm-backports mesa-vulkan-drivers >/dev/null
        render_ok || die "SAPIEN still finds no render device after installing Mesa from bookworm-backports."
        log "SAPIEN render device: ok (lavapipe)"
    else
        die "SAPIEN finds no Vulkan render device. Install a Vulkan driver with VK_KHR_external_semaphore_fd:
  on Debian 12 (as root): add bookworm-backports and run
      apt-get install -t bookworm-backports mesa-vulkan-drivers libvulkan1 libegl1 libgl1
  on other systems: Mesa >= 24.3 (lavapipe) or a GPU driver with Vulkan 1.2, then rerun make setup."
    fi
fi
# ---------------------------------------------------------------- 3. a browser for the teleop tests
if ! command -v chromium >/dev/null 2>&1; then
    if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
        log "installing Debian's chromium (headless browser for the teleop end-to-end test)"
        export DEBIAN_FRONTEND=noninteractive
        apt-get update -qq
        apt-get install -y -qq chromium >/dev/null
    else
        log "note: no chromium on PATH; the teleop browser test will be skipped (install Debian's 'chromium')"
    fi
fi

"$VENV/bin/python" -c "import hl_tasks" || die "import hl_tasks failed"
log "done. Activate with: source .venv/bin/activate"
