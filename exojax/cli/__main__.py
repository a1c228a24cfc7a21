import sys

from exojax.cli import main

sys.exit(main())
