"""``python -m spcoae_torch.cli``: the same as the ``spcoae`` command."""

import sys

from spcoae_torch.cli.main import main

sys.exit(main())
