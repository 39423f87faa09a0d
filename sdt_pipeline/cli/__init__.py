"""Command-line programs: each module parses arguments, calls the library and sets the exit code.

The programs use one BLAS thread per process
(:func:`~sdt_pipeline.measure.workers.one_blas_thread`), set here, before numpy is first
imported (a program's own imports come after this package's): OpenBLAS's idle threads took
~0.3 s of CPU from a bead run of 300 frames. A value already in the environment is kept.
"""

from sdt_pipeline.measure.workers import one_blas_thread

one_blas_thread()
