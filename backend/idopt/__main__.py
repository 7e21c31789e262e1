import sys

from idopt.cli import main

sys.exit(main())
