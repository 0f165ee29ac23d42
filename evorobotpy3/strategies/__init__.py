"""The evolution strategies: pure ask/tell math, no episodes, files or printing.

* ``strategy.py`` — :class:`Strategy`, the base every optimiser extends; option resolution
* ``esbase.py``, ``esoptions.py`` — what CMA-ES, sNES and xNES share: λ, the ``symmetric`` and
  ``wdecay`` switches, the mirrored fold
* ``cmaes.py``, ``snes.py``, ``xnes.py`` — the paper's three ESs (Algorithms A1–A3)
* ``openaies.py``, ``hillclimber.py`` — OpenAI-ES (Adam, centred ranks) and the (1+1) hill
  climbers
* ``ranking.py``, ``sampling.py``, ``denseops.py`` — rank weights/utilities, mirrored directions
  and weight decay, BLAS updates

:data:`BUILTIN_STRATEGIES` lists the classes the registry offers as ``algo = …``.
"""

from .cmaes import CMAES
from .hillclimber import HillClimber
from .openaies import OpenAIES
from .snes import SNES
from .strategy import Strategy
from .xnes import XNES

__all__ = ["BUILTIN_STRATEGIES", "CMAES", "SNES", "XNES", "HillClimber", "OpenAIES", "Strategy"]

#: Every strategy shipped with evorobotpy3, in the order the docs list them.
BUILTIN_STRATEGIES: tuple[type[Strategy], ...] = (CMAES, SNES, XNES, OpenAIES, HillClimber)
