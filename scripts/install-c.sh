#!/usr/bin/env bash
# Installs the C library the way a C/C++ build system consumes it (docs/c-api.md, "Install"):
#   PREFIX/include/dfinenet.h
#   PREFIX/lib/libdfinenet.a, libdfinenet.so.X.Y.Z (soname libdfinenet.so.X.Y for 0.x) + symlinks
#   PREFIX/lib/pkgconfig/dfinenet.pc                 pkg-config --cflags --libs [--static] dfinenet
#   PREFIX/lib/cmake/dfinenet/dfinenetConfig.cmake   find_package(dfinenet) → dfinenet::dfinenet,
#                                                    dfinenet::dfinenet_static
# usage: bash scripts/install-c.sh --prefix DIR [--profile release|dev]   (default: release)
# Builds only libdfinenet; the workspace's features are unified (workspace-hack/), so an
# already built workspace is reused, tract included.
set -euo pipefail
cd "$(dirname "$0")/.."
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-/var/tmp/dfinenet-target}"

prefix="" profile="release"
while [ $# -gt 0 ]; do
  case "$1" in
    --prefix) prefix="$2"; shift 2 ;;
    --profile) profile="$2"; shift 2 ;;
    *) echo "install-c: unknown argument $1 (usage: --prefix DIR [--profile release|dev])" >&2; exit 2 ;;
  esac
done
[ -n "$prefix" ] || { echo "install-c: --prefix DIR is required" >&2; exit 2; }
case "$profile" in
  release) out_dir="$CARGO_TARGET_DIR/release" ;;
  dev) out_dir="$CARGO_TARGET_DIR/debug" ;;
  *) echo "install-c: --profile is release or dev" >&2; exit 2 ;;
esac

cargo build --locked --profile "$profile" -p libdfinenet --lib

version="$(sed -n 's/^version = "\(.*\)"/\1/p' Cargo.toml | head -n1)"
IFS=. read -r major minor _patch <<<"$version"
if [ "$major" = 0 ]; then soname="libdfinenet.so.0.$minor"; else soname="libdfinenet.so.$major"; fi
# What a static Rust library needs from the system, as rustc says for this target.
scratch="$(mktemp -d)"
trap 'rm -rf "$scratch"' EXIT
: >"$scratch/empty.rs"
native_libs="$(cd "$scratch" && rustc --crate-type staticlib --print native-static-libs empty.rs 2>&1 \
  | sed -n 's/.*native-static-libs: //p' | head -n1)"

mkdir -p "$prefix/include" "$prefix/lib/pkgconfig" "$prefix/lib/cmake/dfinenet"
prefix="$(cd "$prefix" && pwd)"
install -m 0644 include/dfinenet.h "$prefix/include/dfinenet.h"
install -m 0644 "$out_dir/libdfinenet.a" "$prefix/lib/libdfinenet.a"
install -m 0755 "$out_dir/libdfinenet.so" "$prefix/lib/libdfinenet.so.$version"
ln -sf "libdfinenet.so.$version" "$prefix/lib/$soname"
ln -sf "$soname" "$prefix/lib/libdfinenet.so"

cat >"$prefix/lib/pkgconfig/dfinenet.pc" <<PC
prefix=$prefix
libdir=\${prefix}/lib
includedir=\${prefix}/include

Name: dfinenet
Description: DFineNet-RT: dense depth and camera ego-motion from RGB and sparse depth
Version: $version
Libs: -L\${libdir} -ldfinenet
Libs.private: $native_libs
Cflags: -I\${includedir}
PC

cmake_libs="$(printf '%s\n' $native_libs | sed 's/^-l//' | paste -sd ';' -)"
cat >"$prefix/lib/cmake/dfinenet/dfinenetConfig.cmake" <<CMAKE
# find_package(dfinenet) for libdfinenet $version (written by scripts/install-c.sh).
# Targets: dfinenet::dfinenet (shared) and dfinenet::dfinenet_static (the archive with the
# system libraries a static Rust library needs).
get_filename_component(_dfinenet_prefix "\${CMAKE_CURRENT_LIST_DIR}/../../.." ABSOLUTE)
if(NOT TARGET dfinenet::dfinenet)
  add_library(dfinenet::dfinenet SHARED IMPORTED)
  set_target_properties(dfinenet::dfinenet PROPERTIES
    IMPORTED_LOCATION "\${_dfinenet_prefix}/lib/libdfinenet.so.$version"
    IMPORTED_SONAME "$soname"
    INTERFACE_INCLUDE_DIRECTORIES "\${_dfinenet_prefix}/include")
endif()
if(NOT TARGET dfinenet::dfinenet_static)
  add_library(dfinenet::dfinenet_static STATIC IMPORTED)
  set_target_properties(dfinenet::dfinenet_static PROPERTIES
    IMPORTED_LOCATION "\${_dfinenet_prefix}/lib/libdfinenet.a"
    INTERFACE_INCLUDE_DIRECTORIES "\${_dfinenet_prefix}/include"
    INTERFACE_LINK_LIBRARIES "$cmake_libs")
endif()
unset(_dfinenet_prefix)
CMAKE

cat >"$prefix/lib/cmake/dfinenet/dfinenetConfigVersion.cmake" <<CMAKE
# 0.x: a minor release may break the ABI, so only the same major.minor is compatible.
set(PACKAGE_VERSION "$version")
if(PACKAGE_FIND_VERSION VERSION_GREATER PACKAGE_VERSION)
  set(PACKAGE_VERSION_COMPATIBLE FALSE)
elseif(PACKAGE_FIND_VERSION_MAJOR EQUAL $major AND ($major GREATER 0 OR PACKAGE_FIND_VERSION_MINOR EQUAL $minor))
  set(PACKAGE_VERSION_COMPATIBLE TRUE)
  if(PACKAGE_FIND_VERSION VERSION_EQUAL PACKAGE_VERSION)
    set(PACKAGE_VERSION_EXACT TRUE)
  endif()
else()
  set(PACKAGE_VERSION_COMPATIBLE FALSE)
endif()
CMAKE

echo "install-c: libdfinenet $version ($profile) installed under $prefix"
