"""`python -m stc_mj.cli ...`: the `stc-mj` command line."""

import sys

from . import main

sys.exit(main())
