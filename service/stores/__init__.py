"""Where the service keeps its state: a registry + job store (SQLite by default) and a blob store (files)."""
