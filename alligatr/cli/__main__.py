"""``python -m alligatr.cli``: the command line, as the ``alligatr-fsm`` script runs it."""

import sys

from alligatr.cli.parser import main

if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
