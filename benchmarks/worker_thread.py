"""Does stepping a run in a worker thread keep the main thread (the service's event loop)
responsive? The main thread sleeps 1 ms at a time while a subsea JSDR run steps in a thread;
the printed figures are how long those sleeps really took.

    python benchmarks/worker_thread.py
"""

import threading
import time

import numpy as np

from idopt import Run, load_scenario


def main() -> None:
    run = Run(load_scenario("subsea_paper"), algorithm="jsdr", seed=1)
    worker = threading.Thread(target=lambda: [run.step() for _ in range(20)])
    lags = []
    worker.start()
    while worker.is_alive():
        start = time.perf_counter()
        time.sleep(0.001)
        lags.append(time.perf_counter() - start)
    ms = np.array(lags) * 1000
    print(
        f"main thread, 1 ms sleeps while 20 JSDR cycles step in a thread: p50 {np.percentile(ms, 50):.1f} ms, "
        f"p95 {np.percentile(ms, 95):.1f} ms, max {ms.max():.1f} ms ({len(ms)} sleeps)"
    )


if __name__ == "__main__":
    main()
