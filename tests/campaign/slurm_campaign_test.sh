#!/usr/bin/env bash
# A campaign through a real Slurm cluster (tools/start_slurm.sh brings up
# one on this machine; CI does): 40 shards submitted with --slurm as an
# array job and a dependent merge, whose campaign.json must equal, byte for
# byte, the --jobs 2 result and `fullslam consistency` for the same seeds.
# Then a planted failing shard: the campaign completes without it, the merge
# names it, and a resubmission runs that shard alone.
#   slurm_campaign_test.sh FULLSLAM   (exit 77: no cluster, skipped)
set -euo pipefail
fullslam=$1
# Only on the cluster tools/start_slurm.sh brings up (its slurm.conf carries
# its marker), or where FULLSLAM_SLURM_PARTITION names a partition to use:
# a test suite never submits jobs to a real cluster by surprise.
partition=${FULLSLAM_SLURM_PARTITION:-}
if [[ -z $partition ]] && grep -qs "^# Written by fullslam's tools/start_slurm.sh" /etc/slurm/slurm.conf; then
  partition=debug
fi
if [[ -z $partition ]] || ! command -v sbatch > /dev/null ||
  ! sinfo -h -o %T 2> /dev/null | grep -Eq 'idle|mixed|allocated'; then
  echo "SKIP: no Slurm cluster of tools/start_slurm.sh here (or set FULLSLAM_SLURM_PARTITION)"
  exit 77
fi
work=$(mktemp -d "${TMPDIR:-/tmp}/fullslam-slurm-XXXXXX")
trap 'rm -rf "$work"' EXIT
cd "$work"
fail() { echo "FAIL: $*" >&2; exit 1; }

cat > spec.json << 'EOF'
{"worlds": ["uniform"], "steps": 60, "estimators": ["ekf", "graph"], "runs": 40, "seed": 777}
EOF
start=$(date +%s.%N)
"$fullslam" campaign spec.json -o slurm --slurm --wait --partition "$partition" --time 00:10:00 --mem 500M \
  | tee slurm.txt
echo "slurm: $(echo "$(date +%s.%N) - $start" | bc) s"
grep -q "campaign complete: 40 of 40 shards done" slurm.txt || fail "the Slurm campaign is incomplete"
grep -q -- "--array=0-39" slurm/slurm/shards.sh || fail "the array job is not 0-39"
"$fullslam" campaign spec.json -o jobs --jobs 2 -q > /dev/null
"$fullslam" consistency --world uniform --steps 60 --estimators ekf,graph --runs 40 --seed 777 \
  -o serial -q > /dev/null
cmp slurm/campaign.json jobs/campaign.json || fail "--slurm and --jobs 2 differ"
cmp slurm/campaign.json serial/campaign.json || fail "--slurm and consistency differ"
# Five shards per task: 8 tasks, the same bytes; a folder whose name holds
# a space, quotes, a % and a $ (the scripts and sbatch's options keep it whole).
packed="packed dir 'q\" %a \$HOME"
"$fullslam" campaign spec.json -o "$packed" --slurm --wait --partition "$partition" --shards-per-task 5 | tee packed.txt
grep -q "submitted 40 shards in 8 tasks" packed.txt || fail "--shards-per-task 5 did not make 8 tasks"
cmp slurm/campaign.json "$packed/campaign.json" || fail "--shards-per-task 5 differs"
[[ -f "$packed/slurm/merge.out" ]] || fail "the merge job's output is not in the folder"

# A shard whose record cannot be written (a folder where it goes).
mkdir -p planted/shards/uniform-s60-n1-r0007.json
set +e
"$fullslam" campaign spec.json -o planted --slurm --wait --partition "$partition" --retries 1 > planted.txt
code=$?
set -e
cat planted.txt
[[ $code == 1 ]] || fail "a campaign with a missing shard exited $code, expected 1"
grep -q "shard uniform-s60-n1-r0007 (seed 784) is missing" planted.txt || fail "the merge does not name the shard"
python3 -c '
import json, sys
c = json.load(open("planted/campaign.json"))
assert not c["complete"], c["complete"]
m = c["shards"]["missing"]
assert [x["id"] for x in m] == ["uniform-s60-n1-r0007"], m
assert m[0]["attempts"] == 2 and m[0]["seed"] == 784, m
' || fail "campaign.json does not report the planted shard"
rmdir planted/shards/uniform-s60-n1-r0007.json
"$fullslam" campaign spec.json -o planted --slurm --wait --partition "$partition" > again.txt
cat again.txt
grep -q "submitted 1 shards in 1 tasks" again.txt || fail "the resubmission did not run the missing shard alone"
grep -q -- "--array=7$" planted/slurm/shards.sh || fail "the resubmitted array is not just 7"
cmp planted/campaign.json jobs/campaign.json || fail "the resubmitted campaign differs"
echo "PASS"
