"""Entry point of the benchmark suite: ``python benchmarks/run.py [--quick] [--only NAME] [--out DIR]``.

The same run and the same defaults as ``optdesign bench``: without ``--out`` a new folder
``optdesign-bench-YYYYmmdd-HHMMSS`` in the current directory. The committed
``benchmarks/REPORT.md`` and ``benchmarks/results/`` are refreshed only by naming this folder:
``python benchmarks/run.py --only NAME --out benchmarks``. The suite's code is the package
module :mod:`optdesign.bench`; this script only makes the checkout's package importable
without installing it.
"""

import os
import sys
from pathlib import Path

# The suite times operations on small dense matrices (12 x 12 to 30 x 30), where BLAS threads cost more
# in synchronisation than they gain, and on a loaded machine make timings erratic (a 12 x 12 triangular
# solve went from 10 us to 0.4 ms). One thread, unless the caller says otherwise; set before numpy loads.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from optdesign.bench import main  # noqa: E402

if __name__ == "__main__":
    raise SystemExit(main())
