"""``motp-train`` that holds after epoch N's checkpoint until a stop signal arrives (or it is killed), so
crash and preemption tests hit an exact point: ``python tests/pausing_train.py N [motp-train overrides]``.
The hold is a trainer epoch hook (``run_training(on_epoch_end=...)``); the rest is motp-train itself."""

from __future__ import annotations

import logging
import sys
import time

from streammotp import train

log = logging.getLogger("streammotp.train")


def hold_after(wanted: int):
    def hook(epoch: int, stop) -> None:
        if epoch != wanted:
            return
        log.warning("holding after the checkpoint of epoch %d until a signal", epoch)
        while stop is None or not stop.requested:
            time.sleep(0.05)

    return hook


def main() -> None:
    wanted = int(sys.argv.pop(1))

    def task(cfg):
        return train.task(cfg, on_epoch_end=[hold_after(wanted)])

    from streammotp.hydra_app import run_app

    run_app("motp-train", train.__doc__, task, train.check_config)


if __name__ == "__main__":
    main()
