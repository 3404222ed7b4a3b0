import sys

from navbot.cli import main

sys.exit(main())
