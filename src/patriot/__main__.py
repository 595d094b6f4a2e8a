import sys

from patriot.cli import main

sys.exit(main())
