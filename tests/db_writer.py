"""Subprocess for the concurrency tests: one run writing batches into a shared database.

usage: db_writer.py URL EXPERIMENT N_BATCHES BATCH_SIZE [--forever]
Prints `run <run_id>` and then `committed <k>` after each batch's transaction committed.
"""

import sys
import time

from db_synth import batch, run_kwargs

from evpipe.db import Store


def main() -> None:
    url, experiment, n_batches, size = sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4])
    forever = "--forever" in sys.argv
    store = Store(url)
    run_id = store.start_run(**run_kwargs(experiment))
    print(f"run {run_id}", flush=True)
    k = 0
    while forever or k < n_batches:
        designs, metrics = batch(size, seed=k, offset=k * size)
        store.write_designs(run_id, designs, metrics, generation=k)
        k += 1
        print(f"committed {k}", flush=True)
        time.sleep(0.01)
    store.finish_run(run_id)


if __name__ == "__main__":
    main()
