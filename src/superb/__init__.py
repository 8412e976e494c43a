"""superb: offline RL via supervised learning with SUPERB return augmentation.

Paster, Pitis, McIlraith, Ba: "Return Augmentation gives Supervised RL Temporal
Compositionality". The package is organised as one module per pipeline stage; see README.md.
"""

from superb.errors import DataError, SuperbError

__all__ = ["DataError", "SuperbError", "__version__"]
__version__ = "0.1.0"
