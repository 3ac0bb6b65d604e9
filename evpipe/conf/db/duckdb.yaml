# Results database (evpipe.db; README, "Results database"): every evaluated design, queryable with SQL.
url: duckdb:///runs/evpipe.duckdb  # any SQLAlchemy URL; a relative path is from the launch directory
cache: true                        # reuse stored results of designs with equal variables and model_hash
lock_timeout_s: 120                # longest wait for another process's transaction on the file
