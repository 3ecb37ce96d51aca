"""Live runs: a diagram in soft real time, streamed to viewers and recorded, with
parameter changes while it runs (session), and the web server that serves them (server)."""
from .recorder import Recorder, column_names
from .session import LiveSession, StopRequested

__all__ = ["LiveSession", "Recorder", "StopRequested", "column_names"]
