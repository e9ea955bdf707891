#!/usr/bin/env bash
# DDP training on this machine: launch/ddp.sh NPROC [motp-train overrides...]
#   e.g. launch/ddp.sh 2 train.epochs=3      (make train-ddp NPROC=2 ARGS="train.epochs=3")
# streammotp.engine.spawn starts NPROC ranks (gloo on CPU with one thread each, NCCL on GPUs) that meet
# through a file and talk over loopback only: no port opens beyond 127.0.0.1 (torchrun's rendezvous
# store would listen on every interface; it stays for runs across machines, launch/SLURM.md). Every rank
# composes the same config; the run folder is pinned here so all ranks agree on it (only rank 0 writes there).
set -euo pipefail
NPROC="${1:?usage: launch/ddp.sh NPROC [overrides...]}"
shift
HERE="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
PY="${PYTHON:-$HERE/.venv/bin/python}"
[ -x "$PY" ] || PY=python3
ROOT="${STREAMMOTP_HOME:-$HERE}"
for arg in "$@"; do case "$arg" in paths.root=*) ROOT="${arg#paths.root=}" ;; esac; done
STAMP="$(date +%Y-%m-%d)/ddp-$(date +%H-%M-%S)-$$"
pinned=()
case " $* " in *" hydra.run.dir="*) ;; *) pinned=("hydra.run.dir=$ROOT/runs/$STAMP") ;; esac
export OMP_NUM_THREADS="${OMP_NUM_THREADS:-1}"
exec "$PY" -m streammotp.engine.spawn "$NPROC" "${pinned[@]}" "$@"
