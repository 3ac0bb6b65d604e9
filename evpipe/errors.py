"""The errors evpipe raises for problems the user can act on, all derived from `EvpipeError`.

Each message is one line naming the key or the source, the value and what is allowed. The
command line prints it as `evpipe: error: <message>` and exits with status 2; anything else that
escapes is a bug and keeps its traceback.
"""


class EvpipeError(Exception):
    """Base of every user-facing evpipe error (the message is one line)."""


class ConfigError(EvpipeError, ValueError):
    """A configuration value is out of range or unknown."""


class CycleError(EvpipeError, ValueError):
    """A driving cycle that cannot be used (unknown name, unreadable or invalid trace)."""


class DecisionError(EvpipeError, ValueError):
    """A decision rule or filter is declared wrongly."""


class StoreError(EvpipeError, RuntimeError):
    """A results-database problem the user can act on."""


class StoreBusy(StoreError):
    """The database stayed locked by another process for longer than the lock timeout."""


class SchemaError(StoreError):
    """The database was written with another schema version (or is not an evpipe database)."""


class ReadOnlyError(StoreError):
    """A statement that could modify the database was given to a read-only store."""


class SQLError(StoreError):
    """The database (or its parser) refused or failed a statement; the message is its first line."""
