"""Command-line programs: each module parses arguments, calls the library and sets the exit code.

The programs' linear algebra is small matrices, in several processes or threads at once (the
frame stage's workers, a decoding thread, MPI ranks): one BLAS thread each, set before numpy
is first imported (a program's own imports come after this package's), so that OpenBLAS's
threads do not wait spinning on the cores the rest needs (~0.3 s of CPU in a bead run of
300 frames). A value already in the environment is kept.
"""

import os as _os

for _name in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    _os.environ.setdefault(_name, "1")
