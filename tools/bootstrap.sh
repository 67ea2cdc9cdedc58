#!/usr/bin/env bash
# Installs everything the build, the demo and the tests need on a fresh machine, and checks the rest.
# Idempotent: a second run only checks. Run as root for the system parts (apt, loopback multicast, sysctl);
# as another user it says what is missing and how to fix it.
#
#   tools/bootstrap.sh              everything (tools/test.sh runs this)
#   tools/bootstrap.sh --network    only loopback multicast and receive buffers (tools/demo.sh, as root)
set -euo pipefail
only_network=false
[ "${1:-}" = "--network" ] && only_network=true
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"

say() { printf 'bootstrap: %s\n' "$*" >&2; }
die() { say "ERROR: $*"; exit 1; }
is_root() { [ "$(id -u)" = 0 ]; }

command -v cargo >/dev/null || die "cargo not found: install Rust with rustup (https://rustup.rs); rust-toolchain.toml selects the version"

if ! $only_network; then
# --- Debian packages ------------------------------------------------------------------------------
# javac + java: the Java interop test compiles a subscriber against the real lcm.jar.
# iproute2: the loopback multicast route. procps: sysctl. xvfb: lcm-spy headless.
need_pkgs=()
command -v javac >/dev/null || need_pkgs+=(default-jdk-headless)
command -v ip >/dev/null || need_pkgs+=(iproute2)
command -v sysctl >/dev/null || need_pkgs+=(procps)
command -v Xvfb >/dev/null || need_pkgs+=(xvfb)
# mount: the reliability soak fills a small tmpfs it mounts (tests/service/test_soak.py, as root).
command -v mount >/dev/null || need_pkgs+=(mount)
# systemd-analyze: the unit tests verify config/systemd/ and rate its sandbox (no running systemd needed).
command -v systemd-analyze >/dev/null || need_pkgs+=(systemd)
# libusb: pyrealsense2's library links it even to play a recording (drivers/python, the RealSense driver).
# (grep reads all of ldconfig's list: `grep -q` would stop early and, under pipefail, fail the pipe.)
ldconfig -p 2>/dev/null | grep 'libusb-1.0.so.0' >/dev/null || need_pkgs+=(libusb-1.0-0)
# python3 and its venv module (Debian splits ensurepip into python3-venv).
command -v python3 >/dev/null || need_pkgs+=(python3)
python3 -c 'import ensurepip, venv' 2>/dev/null || need_pkgs+=(python3-venv)
if [ ${#need_pkgs[@]} -gt 0 ]; then
    is_root || die "missing Debian packages: ${need_pkgs[*]} (run: sudo apt-get install -y ${need_pkgs[*]})"
    say "installing Debian packages: ${need_pkgs[*]}"
    DEBIAN_FRONTEND=noninteractive apt-get update -qq
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "${need_pkgs[@]}" >/dev/null
fi

# --- Python virtualenv under the repo ---------------------------------------------------------------
# Installed with uv (pinned below, itself from PyPI): it unpacks each wheel once into a cache inside the
# venv and hard-links it into place, so a fresh install needs ~4.5 GB of disk at its peak and takes ~15 s,
# where pip holds every downloaded wheel beside the unpacked copy (8.5 GB peak, 75 s; CI once ran out).
# tools/requirements-overrides.txt leaves out triton (1 GB of GPU kernel compilers torch never loads on CPU).
venv="$root/.venv"
req="$root/tools/requirements.txt"
overrides="$root/tools/requirements-overrides.txt"
uv_version=0.13.15
stamp="$venv/.requirements.sha256"
# The pins, the overrides, uv's version and our three Python projects (installed editable: their code is
# live, their metadata is not) decide a reinstall.
projects=("$root/lcm_types/python" "$root/models" "$root/drivers/python")
want="$( (cat "$req" "$overrides"; for p in "${projects[@]}"; do cat "$p/pyproject.toml"; done
          echo "uv $uv_version") | sha256sum | cut -d' ' -f1)"
if [ ! -x "$venv/bin/python" ]; then
    say "creating $venv"
    python3 -m venv "$venv"
fi
if [ "$(cat "$stamp" 2>/dev/null || true)" != "$want" ]; then
    free_mb="$(df -Pm "$venv" | awk 'NR == 2 { print $4 }')"
    if [ "$free_mb" -lt 6000 ]; then
        say "WARNING: $free_mb MB free on the disk of $venv; the Python packages need ~4.5 GB and a cold" \
            "Rust build ~2 GB more (df -h $venv)"
    fi
    say "installing Python packages from tools/requirements.txt, and lcm_types/python, models/ and" \
        "drivers/python (editable), with uv $uv_version"
    "$venv/bin/pip" install -q --disable-pip-version-check --no-cache-dir "uv==$uv_version"
    export UV_CACHE_DIR="$venv/.uv-cache"   # same disk as the venv, so uv hard-links instead of copying
    # The system's certificate store, as pip's: uv's own roots refuse a registry behind a TLS-inspecting
    # proxy unless SSL_CERT_FILE happens to be set (measured here: "invalid peer certificate: UnknownIssuer").
    export UV_SYSTEM_CERTS=1
    "$venv/bin/uv" pip install --quiet --python "$venv/bin/python" -r "$req" --override "$overrides"
    for p in "${projects[@]}"; do
        "$venv/bin/uv" pip install --quiet --python "$venv/bin/python" --no-deps -e "$p"
    done
    echo "$want" >"$stamp"
fi
# The jar of our LCM types (and the RGB-D plugin) for the real lcm-spy; rebuilt only when a source changed.
"$root/tools/lcm-spy" --build-only >/dev/null
fi # only_network

# --- Loopback multicast ---------------------------------------------------------------------------
# LCM's udpm provider sends to 239.255.76.67; on a machine without a multicast route (containers, CI)
# the packets go nowhere. Our tests and the demo use loopback only.
# (Command output is captured before grep: `cmd | grep -q` under pipefail fails when grep exits first.)
if ! grep -q MULTICAST <<<"$(ip link show lo)"; then
    is_root || die "loopback has no MULTICAST flag (run: sudo ip link set lo multicast on)"
    ip link set lo multicast on
fi
if ! grep -q '^multicast 224.0.0.0/4\|^224.0.0.0/4' <<<"$(ip route show table all)"; then
    is_root || die "no multicast route on loopback (run: sudo ip route add 224.0.0.0/4 dev lo)"
    say "adding route 224.0.0.0/4 dev lo"
    ip route add 224.0.0.0/4 dev lo
fi

# --- Socket receive buffers -------------------------------------------------------------------------
# A 640x480 RGB-D frame is ~1.5 MB in ~24 fragments; the kernel default receive buffer (~208 KiB) drops
# most of them. LCM's recv_buf_size URL option is capped by net.core.rmem_max.
want_rmem=16777216
have_rmem="$(sysctl -n net.core.rmem_max)"
if [ "$have_rmem" -lt "$want_rmem" ]; then
    is_root || die "net.core.rmem_max is $have_rmem, need $want_rmem (run: sudo sysctl -w net.core.rmem_max=$want_rmem)"
    sysctl -qw net.core.rmem_max="$want_rmem"
fi
# lcm-spy (and any lcm.jar subscriber) cannot set its receive buffer and keeps net.core.rmem_default: raised so
# the real lcm-spy loses no 640x480 frame (tools/lcm-spy warns when it is lower). System-wide: every socket's
# default, a cost in memory only while a buffer is full.
want_default=8388608
if [ "$(sysctl -n net.core.rmem_default)" -lt "$want_default" ]; then
    if is_root; then
        sysctl -qw net.core.rmem_default="$want_default"
    else
        say "note: net.core.rmem_default is below $want_default; lcm-spy will drop RGB-D frames (sudo sysctl -w net.core.rmem_default=$want_default)"
    fi
fi
if $only_network; then
    say "ok: loopback multicast, rmem_max $(sysctl -n net.core.rmem_max)"
else
    say "ok: venv $venv, loopback multicast, rmem_max $(sysctl -n net.core.rmem_max)"
fi
