"""The real app, whose warm-up waits for a token file: lets test_readiness.py hold a worker in
its start-up for as long as it needs (HNS_TEST_GATE names the directory of tokens)."""

from __future__ import annotations

import os
import time
from pathlib import Path

from service.app import create_app
from service.runtime import Runtime

GATE = Path(os.environ["HNS_TEST_GATE"])
_warm_up = Runtime.warm_up


def gated_warm_up(self: Runtime) -> None:
    while True:  # take a token: renaming it is atomic, so each token lets exactly one worker through
        for token in sorted(GATE.glob("token-*")):
            try:
                token.rename(GATE / f"taken-by-{os.getpid()}")
            except FileNotFoundError:
                continue
            _warm_up(self)
            return
        time.sleep(0.05)


Runtime.warm_up = gated_warm_up  # type: ignore[method-assign]
app = create_app()
