#!/usr/bin/env bash
# Re-fetch the console's third-party files from the npm registry (npm pack, no install, no CDN),
# at the versions app/web/console/static/vendor/VENDOR.md names, and print their SHA-256 digests to
# compare with (or paste into) that file. tests/test_console.py checks the committed files against it.
#
#   bash app/web/console/fetch_vendor.sh            # fetch and overwrite
#   bash app/web/console/fetch_vendor.sh --check    # fetch into a temporary folder and compare only
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
vendor="$here/static/vendor"
check=no
[ "${1:-}" = "--check" ] && check=yes

# package@version  file inside the package  destination under static/vendor
files=(
  "uplot@1.6.32 package/dist/uPlot.iife.min.js uplot/uPlot.iife.min.js"
  "uplot@1.6.32 package/dist/uPlot.min.css uplot/uPlot.min.css"
  "uplot@1.6.32 package/LICENSE uplot/LICENSE"
  "@fontsource/ibm-plex-sans@5.3.0 package/files/ibm-plex-sans-latin-400-normal.woff2 fonts/ibm-plex-sans-latin-400-normal.woff2"
  "@fontsource/ibm-plex-sans@5.3.0 package/files/ibm-plex-sans-latin-600-normal.woff2 fonts/ibm-plex-sans-latin-600-normal.woff2"
  "@fontsource/ibm-plex-sans@5.3.0 package/LICENSE fonts/LICENSE"
)

work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
status=0
for entry in "${files[@]}"; do
  read -r spec inner dest <<< "$entry"
  unpacked="$work/$(echo "$spec" | tr '/@' '__')"
  if [ ! -d "$unpacked" ]; then
    mkdir -p "$unpacked"
    tarball="$(cd "$work" && npm pack --silent "$spec")"
    tar -xzf "$work/$tarball" -C "$unpacked"
  fi
  digest="$(sha256sum "$unpacked/$inner" | cut -d' ' -f1)"
  if [ "$check" = yes ]; then
    if [ "$digest" != "$(sha256sum "$vendor/$dest" | cut -d' ' -f1)" ]; then
      echo "differs: $dest (npm $spec has $digest)" >&2
      status=1
    fi
  else
    mkdir -p "$(dirname "$vendor/$dest")"
    cp "$unpacked/$inner" "$vendor/$dest"
  fi
  echo "$digest  $dest  ($spec)"
done
exit $status
