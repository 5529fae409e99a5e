#!/usr/bin/env bash
# Copy what exists so far under /tmp/w to $OUT (at most 8 files come back: bundle them).
W=/tmp/w
cat $W/timeline.txt 2>/dev/null
tail -c 600 $W/collect.log 2>/dev/null | tr '\r' '\n' | tail -2
tail -3 $W/run_preset.log $W/noexp.log 2>/dev/null | tr '\r' '\n' | grep -v "^\[" | tail -8
cd $W && tar czf $OUT/w.tgz --exclude='*.pt' --exclude='shard-*' --exclude='*.npz' . 2>/dev/null
[ -f /tmp/warpcache.tgz ] && [ $(stat -c %s /tmp/warpcache.tgz) -lt 16000000 ] && cp /tmp/warpcache.tgz $OUT/
ls -la $OUT
