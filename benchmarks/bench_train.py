"""Print the training-speed figures of HybridTD3 (same as ``sadem bench train``).

python benchmarks/bench_train.py [--json] [--preset cpu] [--env auto|synthetic]
"""

import sys

from sadem.cli import main

if __name__ == "__main__":
    sys.exit(main(["bench", "train", *sys.argv[1:]]))
