"""Entry point of the benchmark suite: ``python benchmarks/run.py [--quick] [--only NAME]``.

The suite's code is the package module :mod:`optdesign.bench` (so that
``optdesign bench`` runs the same code); this script only makes the checkout's
package importable without installing it.
"""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from optdesign.bench import main  # noqa: E402

if __name__ == "__main__":
    raise SystemExit(main())
