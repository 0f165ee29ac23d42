"""Controllers: evorobotpy's networks and a network bound to a Gymnasium environment.

* ``net.py`` — :class:`Network` (feed-forward, recurrent, fully recurrent, LSTM; many robots at
  once), the network's ``[POLICY]`` options and their constraints
* ``normalizer.py`` — running observation statistics and the normaliser saved with a genome
* ``policy.py`` — :class:`PolicyTask`: seeded rollouts of a network on any Gymnasium id; the
  ``[POLICY]`` schema
"""
