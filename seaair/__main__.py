"""`python -m seaair ...` is the `seaair` command."""
import sys

from seaair.cli import main

sys.exit(main())
