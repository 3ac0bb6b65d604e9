# Results in PostgreSQL instead of a DuckDB file (server-side concurrency, several hosts).
url: postgresql+psycopg://@127.0.0.1:5432/test
cache: true
lock_timeout_s: 120  # unused for a server database (kept so every db option has the same keys)
