#!/bin/bash
# usage: ./run.sh NAME [recipe.py args...]   -> runs in background, logs to logs/NAME.out
cd "$(dirname "$0")"
export OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 MKL_NUM_THREADS=1
name=$1; shift
nohup /work/main/.venv/bin/python recipe.py --name "$name" "$@" > "logs/$name.out" 2>&1 &
echo $! > "logs/$name.pid"
echo "started $name pid $(cat logs/$name.pid)"
