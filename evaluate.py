"""Entry point for checkpoint evaluation. Not built yet: it arrives with the evaluation issue."""

import sys

if __name__ == "__main__":
    print(
        "error: checkpoint evaluation is not implemented yet (see the evaluation issue)",
        file=sys.stderr,
    )
    sys.exit(2)
