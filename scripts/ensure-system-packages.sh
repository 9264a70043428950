#!/usr/bin/env bash
# Install the system libraries geomanip needs for headless rendering, when they are missing.
#   MuJoCo's EGL backend: libegl1 + Mesa's EGL/GL drivers (llvmpipe renders on the CPU).
#   The OSMesa fallback:  libosmesa6.
#   The sandbox's jail:   bubblewrap (PID, mount, network, IPC and UTS namespaces around each
#                         worker) and libseccomp2 (the system-call filter, through pyseccomp).
#   The web agent's browser tests and benchmark: Debian's chromium at /usr/bin/chromium
#                         (Playwright drives it; `playwright install` is never run).
# Does nothing when everything is present; uses apt-get (as root, or through sudo) otherwise.
set -euo pipefail

missing=()
have_lib() { ldconfig -p 2>/dev/null | grep -q "$1"; }
have_lib 'libEGL.so.1' || missing+=(libegl1)
have_lib 'libEGL_mesa.so.0' || missing+=(libegl-mesa0)
have_lib 'libGL.so.1' || missing+=(libgl1)
have_lib 'libgbm.so.1' || missing+=(libgbm1)
[ -d /usr/lib/x86_64-linux-gnu/dri ] || [ -d /usr/lib/aarch64-linux-gnu/dri ] || missing+=(libgl1-mesa-dri)
python3 -c 'import venv, ensurepip' 2>/dev/null || missing+=(python3-venv)
command -v bwrap >/dev/null 2>&1 || missing+=(bubblewrap)
have_lib 'libseccomp.so.2' || missing+=(libseccomp2)
[ -x /usr/bin/chromium ] || missing+=(chromium)

[ ${#missing[@]} -eq 0 ] && exit 0

if ! command -v apt-get >/dev/null 2>&1; then
  echo "geomanip: missing system packages (${missing[*]}) and no apt-get to install them;" \
       "install the equivalents of Debian's ${missing[*]} with your package manager" >&2
  exit 1
fi
SUDO=""
[ "$(id -u)" -eq 0 ] || SUDO="sudo"
echo "geomanip: installing system packages: ${missing[*]}" >&2
$SUDO apt-get update -qq
DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}"
