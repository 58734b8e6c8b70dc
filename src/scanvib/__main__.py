import sys

from scanvib.cli import main

sys.exit(main())
