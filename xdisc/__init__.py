"""xdisc: the MarXbot swarm simulator (Cython) for swarm aggregation and swarm foraging.

:class:`Simulator` is the compiled world with its step API and the fused evaluation
(``Simulator.evaluate``: whole episodes with the controller network in C).  The Gymnasium
environments live in :mod:`xdisc.envs`; the infrared model in :mod:`xdisc.irmodel`.
"""

from xdisc.core import NINPUTS, NOUTPUTS, RADIUS, Simulator, net_layout

__all__ = ["NINPUTS", "NOUTPUTS", "RADIUS", "Simulator", "net_layout"]
