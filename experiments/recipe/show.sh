#!/bin/bash
cd "$(dirname "$0")"
for f in "$@"; do echo "== $f"; [ -f logs/$f.jsonl ] && python3 -c "
import json
for l in open('logs/$f.jsonl'):
    d=json.loads(l)
    if d['kind']=='eval': print(d['fires'], d['wall_s'], d['score'], end=' | ')
    if d['kind']=='summary': print(); print('hit', d.get('hit_final'), 'last', d.get('last_final'), 'stop', d['train_wall_s'], d['fires'])
"; echo; done
