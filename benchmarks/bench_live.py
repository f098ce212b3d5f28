"""The live stack at lab scale (prints figures): latency, losses, CPU and memory at 4, 16, 50 and 200 drones.

    .venv/bin/python benchmarks/bench_live.py [--drones 4,16,50,200] [--seconds 10] [--both] [--json]

The same as ``swarmpath bench`` (swarmpath/bench/live.py, which says what is measured and how).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from swarmpath.bench.live import add_bench_args, bench

if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_bench_args(parser)
    sys.exit(bench(parser.parse_args()))
