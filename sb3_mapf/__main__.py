import sys

from sb3_mapf.cli import main

sys.exit(main())
