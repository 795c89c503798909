"""TeachingBot: a robot teacher for human handwriting, and the study runner around it.

The package reads like the pipeline (see ``docs/architecture.md``):
``characters`` → ``style`` → ``control`` / ``robot`` → ``study`` (with ``learner`` as the
simulated participant) → ``record`` → ``analysis``; ``cli`` is a thin layer on top.
"""

__version__ = "0.1.0"

from teachingbot_cli import jit_cache as _jit_cache

_jit_cache.configure()
