"""`python -m ipcs_identification.model_check`: the same command as `ros2 run ipcs_identification model_check`."""

import sys

from .cli import main

sys.exit(main())
