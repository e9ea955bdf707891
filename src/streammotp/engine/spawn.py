"""Single-node DDP that opens no network port: ``python -m streammotp.engine.spawn NPROC [motp-train overrides]``.

torchrun's rendezvous store (a TCPStore) listens on every interface, without authentication, whatever
address it is given. On one machine the ranks need no port beyond loopback: they are started here by
``torch.multiprocessing`` and meet through a file (``init_method=file://`` in a private temporary folder);
gloo's connections between ranks use the loopback device (``GLOO_SOCKET_IFNAME=lo``), NCCL's bootstrap too
(``NCCL_SOCKET_IFNAME=lo``). ``launch/ddp.sh``, ``make train-ddp`` and sweeps with ``sweep.nproc > 1`` start
DDP this way; runs across machines keep torchrun (``launch/SLURM.md``). SIGTERM / SIGINT are passed on to
every rank (each checkpoints and stops as a single process does); the exit code is the first failing
rank's, else 0. SIGUSR1 to a rank prints the stacks of its threads to stderr (a stuck rank's diagnosis).
"""

from __future__ import annotations

import faulthandler
import os
import signal
import sys
import tempfile

USAGE = "usage: python -m streammotp.engine.spawn NPROC [motp-train overrides ...]"
GRACE_S = 60.0
"""Once a rank has exited with an error (or after a signal), how long the others get to checkpoint and end
before they are terminated."""


def _rank(local_rank: int, nproc: int, init: str, overrides: list[str]) -> None:
    """One rank: torchrun's environment variables and the rendezvous file, then ``motp-train`` with ``overrides``."""
    os.environ.update(RANK=str(local_rank), LOCAL_RANK=str(local_rank), WORLD_SIZE=str(nproc),
                      LOCAL_WORLD_SIZE=str(nproc))
    from streammotp.engine.distributed import meet_at
    from streammotp.train import main

    faulthandler.register(signal.SIGUSR1, all_threads=True)  # kill -USR1 <rank>: its threads' stacks to stderr
    meet_at(init)
    sys.argv = ["motp-train", *overrides]

    main()


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    if not argv or not argv[0].isdigit() or int(argv[0]) < 1:
        print(USAGE, file=sys.stderr)
        return 2
    nproc, overrides = int(argv[0]), argv[1:]
    import torch.multiprocessing as mp

    os.environ.update(GLOO_SOCKET_IFNAME="lo", NCCL_SOCKET_IFNAME="lo")  # inherited by the ranks
    with tempfile.TemporaryDirectory(prefix="streammotp-ddp-") as folder:  # mode 0700: this user's only
        init = f"file://{os.path.join(folder, 'rendezvous')}"
        ctx = mp.start_processes(_rank, args=(nproc, init, overrides), nprocs=nproc, join=False, start_method="spawn")

        def forward(signum, frame):
            for p in ctx.processes:
                if p.is_alive():
                    os.kill(p.pid, signum)

        previous = {s: signal.signal(s, forward) for s in (signal.SIGTERM, signal.SIGINT)}
        try:
            while not ctx.join(grace_period=GRACE_S):
                pass
        except mp.ProcessExitedException as err:
            print(f"streammotp.engine.spawn: rank {err.error_index} exited with code {err.exit_code}", file=sys.stderr)
            code = err.exit_code
            return code if code > 0 else 128 - code if code < 0 else 1  # a rank killed by signal N: 128 + N
        except mp.ProcessRaisedException as err:
            print(f"streammotp.engine.spawn: rank {err.error_index} failed:\n{err}", file=sys.stderr)
            return 1
        finally:
            for s, handler in previous.items():
                signal.signal(s, handler)
    return 0


if __name__ == "__main__":
    sys.exit(main())
