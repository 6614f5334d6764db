"""The ``commap`` command line and everything offline (experiments, recordings, replay)."""

from .threads import limit_threads

limit_threads()  # before numpy loads anywhere in this process (see tools/threads.py)
