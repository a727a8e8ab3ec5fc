"""Python-side benchmark of skoop._native against numpy; same as `skoop bench native`."""

import sys

from skoop.cli import main

if __name__ == "__main__":
    sys.exit(main(["bench", "native", *sys.argv[1:]]))
