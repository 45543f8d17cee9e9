#!/usr/bin/env bash
# Install the MuJoCo shared library that maple-env-mujoco (mujoco-rs) links against.
#
# Why a wheel: the PyPI wheel mujoco==3.17.0 ships libmujoco.so.3.17.0, which needs only
# libc/libm/libdl/libpthread/librt, and pip can fetch it by name from the default index.
# The wheel's sha256 is pinned below, so a changed file is refused.
#
# Result: third_party/mujoco/lib/{libmujoco.so.3.17.0, libmujoco.so -> libmujoco.so.3.17.0}
# (git-ignored). .cargo/config.toml points MUJOCO_DYNAMIC_LINK_DIR there and the build
# scripts of env_plugins/mujoco and cli add it as rpath. Idempotent: a second run does nothing.
set -euo pipefail

MUJOCO_VERSION=3.17.0
WHEEL=mujoco-3.17.0-cp311-cp311-manylinux_2_27_x86_64.manylinux_2_28_x86_64.whl
WHEEL_SHA256=d66928d86a2d1b601bbaa4dc11db50214d17d5301bb8afd84721313b67ff0874
PYTHON=${PYTHON:-python3}

ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
LIB_DIR="$ROOT/third_party/mujoco/lib"
LIB="$LIB_DIR/libmujoco.so.$MUJOCO_VERSION"

if [[ -f "$LIB" && -L "$LIB_DIR/libmujoco.so" ]]; then
    echo "setup_mujoco: $LIB already installed, nothing to do"
    exit 0
fi

case "$(uname -s)-$(uname -m)" in
    Linux-x86_64) ;;
    *) echo "setup_mujoco: only Linux x86_64 is supported (the pinned wheel is manylinux x86_64)" >&2; exit 1 ;;
esac

TMP=$(mktemp -d)
trap 'rm -rf "$TMP"' EXIT

# --python-version/--platform pin the wheel whatever the local Python is, so the checksum holds.
"$PYTHON" -m pip download --quiet --no-deps --only-binary=:all: \
    --python-version 3.11 --implementation cp --abi cp311 \
    --platform manylinux_2_28_x86_64 \
    -d "$TMP" "mujoco==$MUJOCO_VERSION"

if [[ ! -f "$TMP/$WHEEL" ]]; then
    echo "setup_mujoco: pip did not produce $WHEEL; got: $(ls "$TMP")" >&2
    exit 1
fi
echo "$WHEEL_SHA256  $TMP/$WHEEL" | sha256sum --check --quiet - || {
    echo "setup_mujoco: sha256 mismatch for $WHEEL" >&2
    exit 1
}

mkdir -p "$LIB_DIR"
"$PYTHON" - "$TMP/$WHEEL" "$LIB_DIR" "$MUJOCO_VERSION" <<'PY'
import sys, zipfile, os
wheel, out, ver = sys.argv[1:]
name = f"mujoco/libmujoco.so.{ver}"
with zipfile.ZipFile(wheel) as z:
    data = z.read(name)
tmp = os.path.join(out, f"libmujoco.so.{ver}.tmp")
with open(tmp, "wb") as f:
    f.write(data)
os.chmod(tmp, 0o755)
os.replace(tmp, os.path.join(out, f"libmujoco.so.{ver}"))
PY
ln -sfn "libmujoco.so.$MUJOCO_VERSION" "$LIB_DIR/libmujoco.so"
echo "setup_mujoco: installed $LIB"
