"""``python -m scanvib``: the console script (:func:`scanvib_launch.main`)."""

import sys

from scanvib_launch import main

sys.exit(main())
