import sys

from discoforcing.cli import main

sys.exit(main())
