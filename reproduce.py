"""reproduce.py: every experiment of the paper in one command (not built yet)."""

import sys

if __name__ == "__main__":
    sys.exit("reproduce.py is not built yet: the experiments land with the reproduce.py issue.")
