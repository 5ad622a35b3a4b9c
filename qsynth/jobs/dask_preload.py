"""Preloaded by the workers of :class:`qsynth.jobs.engines.DaskEngine`'s LocalCluster.

A Ctrl-C at the terminal reaches the whole process group; the command ends the cluster
itself, so its workers ignore SIGINT (dask would otherwise print each worker's traceback).
"""

import signal
import threading


def dask_setup(worker) -> None:
    """Ignore SIGINT in this worker process (its event loop runs in the main thread)."""
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.SIG_IGN)
