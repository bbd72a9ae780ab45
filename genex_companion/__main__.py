import sys

from genex_companion.cli import main

sys.exit(main())
