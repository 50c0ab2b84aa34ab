"""CPU of the operator console (textual app, headless) fed by the in-memory simulated stack at 30 Hz.

Prints, per scenario, the share of one core the console process used over the measurement window (process CPU
time / wall time, after a warm-up), and how many panel redraws it made. Scenarios: ``idle`` (stack up, the actor
at rest: frames, IDLE signals and joint states keep arriving), ``episodes`` (repeated reaching episodes with
decisions and reactions), ``down`` (no stack: the console waits for a master).

    python bench/bench_console.py                      # every scenario, 10 s each, the configured refresh rate
    python bench/bench_console.py --seconds 20 --scenarios idle --refresh 30

The simulated stack runs in the same process (as rospy's callbacks do), so its own cost is included.
"""

from __future__ import annotations

import argparse
import asyncio
import os
import time


def measure(scenario: str, seconds: float, refresh: float | None, warmup: float = 2.0) -> tuple[float, int]:
    """(share of one core, panel redraws) of the console over ``seconds`` s after ``warmup`` s."""
    from dmp_recognition.console.config import load_config
    from dmp_recognition.console.main import build_app
    from dmp_recognition.testing.console_fake import FakeStackClient

    overrides = {"display": {"refresh_rate": refresh}} if refresh else {}
    cfg = load_config(None, overrides)
    client = FakeStackClient(stack_up=scenario != "down", simulate=scenario != "down", idle=scenario == "idle")
    app = build_app(cfg, client)
    result: dict = {}

    async def run() -> None:
        async with app.run_test(headless=True, size=(160, 50)):
            await asyncio.sleep(warmup)
            c0, w0, r0 = time.process_time(), time.monotonic(), app.redraws
            await asyncio.sleep(seconds)
            result["cpu"] = (time.process_time() - c0) / (time.monotonic() - w0)
            result["redraws"] = app.redraws - r0

    asyncio.run(run())
    return result["cpu"], result["redraws"]


def main() -> None:
    """Entry point."""
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--seconds", type=float, default=10.0, help="measurement window per scenario, s")
    p.add_argument("--scenarios", nargs="+", default=["idle", "episodes", "down"], choices=["idle", "episodes", "down"])
    p.add_argument("--refresh", type=float, default=None, help="display.refresh_rate, Hz (default: the config's)")
    a = p.parse_args()
    print(
        f"console CPU, headless, {a.seconds:g} s per scenario, refresh {a.refresh or 'from config'} Hz, "
        f"{os.cpu_count()} CPUs"
    )
    for sc in a.scenarios:
        cpu, redraws = measure(sc, a.seconds, a.refresh)
        print(f"{sc:9s} {100 * cpu:5.1f} % of one core, {redraws / a.seconds:5.1f} redraws/s")


if __name__ == "__main__":
    main()
