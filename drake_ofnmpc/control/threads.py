"""One BLAS thread inside every controller sample.

The dense QP and the condensing are small numpy linear algebra (tens of
variables), for which a BLAS thread pool costs far more than it saves: on
a loaded 2-core machine `numpy.linalg.solve` took 1.3 ms per call with the
default threading and 0.05 ms with one thread. `one_blas_thread()` sets
every BLAS library's thread count to one for the duration of a sample and
restores it after (threadpoolctl's controllers of the loaded libraries,
found once per process; about 10 µs per sample on a loaded machine), so a
user's own numpy elsewhere in the process keeps its threads.

`no_collection_pause()` holds Python's cyclic garbage collector off for a
sample's duration: a full collection of a large heap (measured 15 ms on
the two-link arm's loop, 20–40 ms in a process that also holds the
benchmark's peers) would otherwise land inside a sample at random and
overrun its deadline. The collector is re-enabled after (if it was on), so
a pending collection runs between samples.
"""

import contextlib
import functools
import gc


@functools.lru_cache(maxsize=1)
def blas_libraries() -> tuple:
    """threadpoolctl's controllers of the BLAS libraries loaded now."""
    from threadpoolctl import ThreadpoolController

    return tuple(ThreadpoolController().select(user_api="blas").lib_controllers)


@contextlib.contextmanager
def one_blas_thread():
    """Every BLAS library at one thread inside, as it was after."""
    libs = blas_libraries()
    before = [lib.get_num_threads() for lib in libs]
    for lib, n in zip(libs, before):
        if n != 1:
            lib.set_num_threads(1)
    try:
        yield
    finally:
        for lib, n in zip(libs, before):
            if n != 1:
                lib.set_num_threads(n)


@contextlib.contextmanager
def no_collection_pause():
    """Python's cyclic garbage collector off inside, as it was after."""
    was = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if was:
            gc.enable()
