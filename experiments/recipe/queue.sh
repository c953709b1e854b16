#!/bin/bash
# usage: ./queue.sh FILE  -- runs each line "NAME args..." of FILE in sequence (one training at a time)
cd "$(dirname "$0")"
export OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 MKL_NUM_THREADS=1
while read -r name args; do
  [ -z "$name" ] && continue
  /work/main/.venv/bin/python recipe.py --name "$name" $args > "logs/$name.out" 2>&1
done < "$1"
