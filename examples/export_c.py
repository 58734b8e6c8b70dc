"""Export the sampled controller as portable C99 with test vectors.

Exports the ``mems`` design (the paper's controller sampled at 1 kHz, with
MEMS accelerometers) with the input limited to |u| ≤ 0.5, in double
precision, with :func:`scanvib.export_c`, and lists the files written: the
controller ``scanvib_ctrl.h``/``.c`` (no dynamic memory, only ``<math.h>``),
test vectors from a closed-loop run of the Python controller, the C program
``test_vectors.c`` that replays them, a README and a manifest. To check the
C code on this machine::

    cd FOLDER && cc -std=c99 -O2 -o test_vectors test_vectors.c scanvib_ctrl.c -lm
    ./test_vectors vectors.csv

Writes into the folder given as the first argument, or into a temporary
folder that is removed afterwards. Run: ``python examples/export_c.py [FOLDER]``.
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

from scanvib import PRESETS, export_c


def run(folder: Path) -> None:
    config = PRESETS["mems"].with_values("actuator", u_max=0.5)
    export_c(config, folder, sample_rate=1000.0, precision="float64")
    for path in sorted(folder.iterdir()):
        print(f"{path.name:<18} {path.stat().st_size:8d} bytes")


def main() -> None:
    if len(sys.argv) > 1:
        folder = Path(sys.argv[1])
        folder.mkdir(parents=True, exist_ok=True)
        run(folder)
    else:
        with tempfile.TemporaryDirectory(prefix="scanvib-export-") as tmp:
            run(Path(tmp))


if __name__ == "__main__":
    main()
