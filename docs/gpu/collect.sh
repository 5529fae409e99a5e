#!/usr/bin/env bash
# Copy what exists so far under /tmp/w to $OUT (at most 8 files come back: bundle them).
W=/tmp/w
cat $W/timeline.txt 2>/dev/null
tail -c 600 $W/collect.log 2>/dev/null | tr '\r' '\n' | tail -2
tail -3 $W/run_preset.log $W/noexp.log $W/variant.log $W/a.log $W/b.log $W/c.log 2>/dev/null | tr '\r' '\n' | grep -v "^\[" | tail -8
cd $W && tar czf $OUT/w.tgz --exclude='*.pt' --exclude='shard-*' --exclude='*.npz' . 2>/dev/null
# The box training's state, for the next session to resume (docs/GPU_RUNBOOK.md): the
# checkpoint, best.pt, the metrics so far and the teacher's stage output, in 15 MiB pieces.
# run-preset's training (box/train) or, from ab.sh, run a's (a/, packed as train/).
if [ -f $W/box/train/checkpoint.pt ]; then
  (cd $W/box && tar cf - teacher.json train/checkpoint.pt train/best.pt train/metrics.jsonl 2>/dev/null) | split -b 15m -d - $OUT/resume.tar.
elif [ -f $W/a/checkpoint.pt ]; then
  (cd $W && tar cf - --transform 's,^a/,train/,' a/checkpoint.pt a/best.pt a/metrics.jsonl 2>/dev/null) | split -b 15m -d - $OUT/resume.tar.
fi
[ -f /tmp/warpcache.tgz ] && [ $(stat -c %s /tmp/warpcache.tgz) -lt 16000000 ] && cp /tmp/warpcache.tgz $OUT/
ls -la $OUT
