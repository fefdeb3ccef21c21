"""`python -m keplerfast`; `main` is also the `keplerfast` console script."""

import sys

from .cli import main

if __name__ == "__main__":
    sys.exit(main())
