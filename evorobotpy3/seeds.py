"""The seed scheme: every random number of a run is a pure function of the run seed.

Job seeds are 32-bit hashes (splitmix64 mixing) of a tuple (run seed, purpose, ...), so
seeds for different purposes never collide systematically (the reference reused
``seed + gen·λ + k`` for both noise and episodes) and nothing depends on how many workers
evaluate, or in which order.  The strategy's generator is seeded with a
:class:`numpy.random.SeedSequence` of (run seed, purpose, generation).

* ``sampling_rng(run_seed, gen)``  – the generator a strategy's ``ask`` draws from;
* ``candidate_seed(run_seed, gen, k)`` – the job seed of candidate/pair k in generation gen;
* ``test_seed(run_seed, t)`` – post-evaluation episode t (the same every generation);
* ``init_seed(run_seed)`` – initial genome (network weights, Rosenbrock's x0);
* ``restart_seed(run_seed, r)`` – initial genome of restart r ≥ 1 (``[ALGO] restarts``);
* ``episode_seed(job_seed, e)`` – episode e of a multi-episode job (env reset and noise);
* ``heldout_seed(run_seed, t)`` – held-out episode t, evaluated once the run has finished.

Every job seed of a run, and so every episode seed it uses, is below 2³²; held-out job
seeds are 2³² plus a hash, and :func:`episode_seed` keeps a job seed's high word, so a
held-out episode can never be one that selection or post-evaluation saw.

Run seeds are the integers 0 … :data:`RUN_SEED_MAX` (2⁶³ − 1): the hashes absorb 64-bit
words, so a larger seed would alias a smaller one, and a checkpoint stores the seed as a
signed 64-bit integer.  :func:`check_run_seeds` refuses anything else.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

__all__ = ["HELDOUT_BASE", "RUN_SEED_MAX", "candidate_seed", "candidate_seeds",
           "check_run_seeds", "episode_seed", "heldout_seed", "init_seed", "restart_seed",
           "sampling_rng", "test_seed"]

#: The largest run seed (the smallest is 0).
RUN_SEED_MAX = 2**63 - 1

_SAMPLING, _CANDIDATE, _TEST, _INIT, _EPISODE, _HELDOUT, _RESTART = 1, 2, 3, 4, 5, 6, 7

#: Held-out job seeds start here: every other seed of a run is a 32-bit hash, below it.
HELDOUT_BASE = 1 << 32


_MASK = (1 << 64) - 1
_GOLDEN = 0x9E3779B97F4A7C15


def _mix(z: int) -> int:
    """The splitmix64 finaliser: a bijective, well-mixing map of 64-bit integers."""
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9 & _MASK
    z = (z ^ (z >> 27)) * 0x94D049BB133111EB & _MASK
    return z ^ (z >> 31)


def _absorb(h: int, word: int) -> int:
    return _mix((h + (int(word) & _MASK) + _GOLDEN) & _MASK)


def _derive_many(prefix: tuple[int, ...], lasts: Iterable[int]) -> list[int]:
    """32-bit hashes of (prefix..., last) for every ``last``; the prefix is hashed once."""
    h = _GOLDEN
    for word in prefix:
        h = _absorb(h, word)
    return [_absorb(h, last) >> 32 for last in lasts]


def _derive(*words: int) -> int:
    return _derive_many(words[:-1], words[-1:])[0]


def check_run_seeds(first: int, count: int = 1) -> None:
    """Raise ValueError unless ``first`` … ``first + count - 1`` are all run seeds (integers
    in [0, RUN_SEED_MAX]) and ``count`` >= 1."""
    if count < 1:
        raise ValueError(f"at least one run seed is needed, got {count}")
    if not 0 <= first <= RUN_SEED_MAX:
        raise ValueError(f"run seed {first} is outside [0, {RUN_SEED_MAX}]")
    if first + count - 1 > RUN_SEED_MAX:
        raise ValueError(f"run seeds {first} to {first + count - 1} pass {RUN_SEED_MAX}, the "
                         "largest run seed")


def sampling_rng(run_seed: int, gen: int) -> np.random.Generator:
    """Generator used by the strategy in generation ``gen`` (0-based)."""
    return np.random.default_rng(np.random.SeedSequence([int(run_seed), _SAMPLING, int(gen)]))


def candidate_seed(run_seed: int, gen: int, k: int) -> int:
    """Job seed of seed index k (a candidate, or a symmetric pair) in generation gen."""
    return _derive(run_seed, _CANDIDATE, gen, k)


def candidate_seeds(run_seed: int, gen: int, ks: Iterable[int]) -> list[int]:
    """:func:`candidate_seed` for every index in ``ks`` (the shared prefix hashed once)."""
    return _derive_many((run_seed, _CANDIDATE, gen), ks)


def test_seed(run_seed: int, t: int) -> int:
    """Job seed of post-evaluation episode t; fixed over the run, so test scores compare."""
    return _derive(run_seed, _TEST, t)


def init_seed(run_seed: int) -> int:
    """Seed of the initial genome."""
    return _derive(run_seed, _INIT)


def restart_seed(run_seed: int, restart: int) -> int:
    """Seed of the initial genome of restart ``restart`` (1, 2, ...; the first search
    starts from :func:`init_seed`)."""
    return _derive(run_seed, _RESTART, restart)


def episode_seed(job_seed: int, e: int) -> int:
    """Seed of episode e (0-based) inside a job with seed ``job_seed``: a 32-bit hash, plus
    the job seed's bits above 2³² (zero for every job of a run; one for held-out jobs)."""
    return (int(job_seed) >> 32 << 32) | _derive(job_seed, _EPISODE, e)


def heldout_seed(run_seed: int, t: int) -> int:
    """Job seed of held-out episode t of run ``run_seed``: :data:`HELDOUT_BASE` plus a
    32-bit hash, so its episodes differ from every episode the run itself used."""
    return HELDOUT_BASE + _derive(run_seed, _HELDOUT, t)
