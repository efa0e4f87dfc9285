"""The twin's memory: the charges it replayed, calibrated or followed, in a database
(:mod:`~ladle_twin_ros.history.store`). Plant I/O like ``io/``, apart because it is a server a
plant runs (PostgreSQL), not a file format."""


class HistoryError(Exception):
    """The history database cannot be used (unreachable, refused, a newer schema): one line."""
