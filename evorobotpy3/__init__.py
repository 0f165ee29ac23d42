"""evorobotpy3: evolution strategies for evolutionary robotics.

The framework knows no concrete task; tasks register themselves in
:mod:`evorobotpy3.registry` (the ``environments`` package does so when imported).
"""

__version__ = "0.1.0"
