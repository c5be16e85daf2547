# Re-export shim: spider/loop.py still says `from slam import se2`; delete this file once loop.py imports se2.
from se2 import *  # noqa: F401,F403
from se2 import wrap as wrap_angle  # noqa: F401  (the old name, for branches written before se2/)
