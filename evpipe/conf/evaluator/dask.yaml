# Simulate on a Dask cluster (evpipe.distributed): each batch is split into chunks, one task per
# chunk, spread evenly over the workers; only this process (the driver) writes the database.
kind: dask
address: null      # scheduler of a running cluster, e.g. tcp://10.0.0.5:8786; null or '': LocalCluster
n_workers: 2       # LocalCluster only: worker processes, one thread each
chunk_size: 256    # most designs per task (bounds a worker's peak memory)
timeout_s: 60      # longest wait to reach the scheduler and find a worker
