#!/usr/bin/env bash
# Regenerates data/ into a temporary folder and fails unless every file is
# byte-identical to the committed one.
set -euo pipefail
bin=$1
data=$2
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
"$data/make_data.sh" "$bin" "$work"
status=0
for f in "$work"/*; do
  name=$(basename "$f")
  if ! cmp -s "$f" "$data/$name"; then
    echo "data/$name differs from what data/make_data.sh writes now" >&2
    status=1
  fi
done
echo "checked $(ls "$work" | wc -l) files"
exit $status
