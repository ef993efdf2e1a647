#!/usr/bin/env bash
# Pack Warp's kernel cache (~/.cache/warp) into DIR/warp_cache.tgz for a later machine's WARP_CACHE
# (tools/gpu_blind_run.sh unpacks it, so Warp need not compile its kernels again).
#   usage: bash tools/warp_cache_pack.sh DIR
# Binaries (.cubin, .ptx, and .o for modules run on the host) and their .meta only: Warp loads a
# cached module from those, and the generated sources (.cu, .cpp) would about double the pack. A pack
# over 15 MiB (a call brings back 16 MiB per file at most) is split into warp_cache.tgz.part_00, _01,
# ... (bring them all back; WARP_CACHE=warp_cache.tgz reads the parts). Packed under temporary names
# first, so a pack that fails (no cache, a full disk) leaves the earlier one as it was.
set -u
dir=${1:?usage: warp_cache_pack.sh DIR}
tmp=$dir/.warp_cache.tgz.tmp
fail() { rm -f "$tmp" "$dir"/.warp_cache.tgz.part_*; echo "$1" >&2; exit 1; }
tar czf "$tmp" -C ~/.cache --exclude='*.cu' --exclude='*.cpp' warp 2>/dev/null || fail "no Warp kernel cache to pack"
if [ "$(stat -c %s "$tmp")" -le $((15 * 1024 * 1024)) ]; then
  mv "$tmp" "$dir/warp_cache.tgz" && rm -f "$dir"/warp_cache.tgz.part_*   # the file wins over parts
  exit
fi
split -b 15M -d "$tmp" "$dir/.warp_cache.tgz.part_" || fail "cannot split the kernel-cache pack in $dir"
rm -f "$tmp" "$dir"/warp_cache.tgz "$dir"/warp_cache.tgz.part_*
for p in "$dir"/.warp_cache.tgz.part_*; do mv "$p" "$dir/${p##*/.}"; done
