#!/usr/bin/env bash
# Run a make target of this work tree inside a fresh root of another Debian release.
#
#   .ci/other-debian.sh [RELEASE] [TARGET]     RELEASE: 12 | 13 | other (default), TARGET: test (default)
#
# The root is made with debootstrap (minbase) from the Debian mirror of the
# host's own apt sources, gets the host's CA bundle and pip configuration (pip
# cannot verify its index without them), and proc, sys, dev and dev/pts
# mounted (hwloc and VTK misbehave without them).  The work tree's files
# (tracked and untracked, not ignored) are copied in as a clean tree, then
# `make TARGET` runs there as root: the README's command, unchanged.
#
# The root is kept under $FEGRAN_ROOTS (default /var/tmp/fegran-roots) and
# reused by the next run; `FEGRAN_FRESH_ROOT=1` makes it anew.  Must run as
# root (debootstrap, mount, chroot).
set -euo pipefail

here=$(cd "$(dirname "$0")/.." && pwd)
release=${1:-other}
target=${2:-test}

host=$(. /etc/os-release && echo "${VERSION_ID:-}")
if [ "$release" = other ]; then
  case "$host" in
    12) release=13 ;;
    13) release=12 ;;
    *) echo "other-debian: host is not Debian 12 or 13 (VERSION_ID=$host); name the release" >&2; exit 2 ;;
  esac
fi
case "$release" in
  12) suite=bookworm ;;
  13) suite=trixie ;;
  *) echo "other-debian: RELEASE must be 12, 13 or other; got '$release'" >&2; exit 2 ;;
esac
[ "$(id -u)" = 0 ] || { echo "other-debian: must run as root (debootstrap, mount, chroot)" >&2; exit 2; }

# The Debian archive of the host's own apt sources (deb822 or one-line format).
mirror=$(
  set +o pipefail
  { cat /etc/apt/sources.list.d/*.sources 2>/dev/null | awk '/^URIs:/ {print $2}';
    cat /etc/apt/sources.list /etc/apt/sources.list.d/*.list 2>/dev/null \
      | awk '$1 == "deb" {for (i = 2; i <= NF; i++) if ($i ~ /^[a-z]+:\/\//) {print $i; break}}'; } \
  | grep -E '/debian/?$' | head -n 1) || true
mirror=${mirror:-http://deb.debian.org/debian}

roots=${FEGRAN_ROOTS:-/var/tmp/fegran-roots}
root=$roots/debian$release
t_start=$(date +%s)

if [ "${FEGRAN_FRESH_ROOT:-0}" = 1 ] && [ -d "$root" ]; then
  for m in dev/pts dev sys proc; do umount -l "$root/$m" 2>/dev/null || true; done
  rm -rf --one-file-system "$root"
fi
if ! command -v debootstrap >/dev/null; then
  echo "other-debian: installing debootstrap" >&2
  apt-get update -q >/dev/null && DEBIAN_FRONTEND=noninteractive apt-get install -y -q debootstrap >/dev/null
fi
if [ ! -e "$root/.fegran-root-ok" ]; then
  echo "other-debian: debootstrap $suite from $mirror into $root" >&2
  rm -rf --one-file-system "$root"
  mkdir -p "$roots"
  debootstrap --variant=minbase --include=make,ca-certificates,git "$suite" "$root" "$mirror" >"$roots/debootstrap$release.log" 2>&1 \
    || { tail -n 30 "$roots/debootstrap$release.log" >&2; exit 1; }
  touch "$root/.fegran-root-ok"
fi

# Host files the root needs: DNS, CA bundle (pip's cert setting points there), pip configuration.
cp /etc/resolv.conf "$root/etc/resolv.conf"
mkdir -p "$root/etc/ssl/certs"
cp /etc/ssl/certs/ca-certificates.crt "$root/etc/ssl/certs/ca-certificates.crt"
[ -f /etc/pip.conf ] && cp /etc/pip.conf "$root/etc/pip.conf"

mounted=()
cleanup() {
  for ((i = ${#mounted[@]} - 1; i >= 0; i--)); do umount -l "${mounted[$i]}" 2>/dev/null || true; done
}
trap cleanup EXIT
for m in proc sys dev dev/pts; do
  mkdir -p "$root/$m"
  if ! mountpoint -q "$root/$m"; then
    case $m in
      proc) mount -t proc proc "$root/proc" ;;
      sys) mount --rbind /sys "$root/sys" ;;
      *) mount --bind "/$m" "$root/$m" ;;
    esac
    mounted+=("$root/$m")
  fi
done

# A clean tree: the files git would commit (tracked + untracked, not ignored), nothing else.
dest=/root/$(basename "$here")
rm -rf "$root$dest"
mkdir -p "$root$dest"
(cd "$here" && git ls-files -z -co --exclude-standard | tar --null -T - --ignore-failed-read -cf - 2>/dev/null) \
  | tar -C "$root$dest" -xf -

echo "other-debian: make $target on Debian $release ($suite), host Debian $host" >&2
t_make=$(date +%s)
set +e
chroot "$root" /usr/bin/env -i HOME=/root PATH=/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin \
  LANG=C.UTF-8 CI="${CI:-}" TERM=dumb bash -c "cd $dest && make $target"
rc=$?
set -e
t_end=$(date +%s)
echo "other-debian: Debian $release make $target: exit $rc, $((t_end - t_make)) s (root ready after $((t_make - t_start)) s)" >&2
exit $rc
