# cython: language_level=3
"""A small seedable random number generator: xoshiro256** seeded through splitmix64.

Header-only (inline functions): each simulator owns its own 4-word state, so any number of
independent simulators can run in one process.  Reference: Blackman & Vigna, "Scrambled
linear pseudorandom number generators" (2018); the code below is written from the paper's
description.
"""

from libc.stdint cimport uint64_t


cdef inline uint64_t rotl64(uint64_t x, int k) noexcept nogil:
    return (x << k) | (x >> (64 - k))


cdef inline uint64_t splitmix64_next(uint64_t* s) noexcept nogil:
    """Advance a splitmix64 state and return its output (used only to seed xoshiro)."""
    s[0] += <uint64_t>0x9E3779B97F4A7C15ULL
    cdef uint64_t z = s[0]
    z = (z ^ (z >> 30)) * <uint64_t>0xBF58476D1CE4E5B9ULL
    z = (z ^ (z >> 27)) * <uint64_t>0x94D049BB133111EBULL
    return z ^ (z >> 31)


cdef inline void rng_seed(uint64_t* state, uint64_t seed) noexcept nogil:
    """Fill the 4-word xoshiro state from one 64-bit seed (never all zero)."""
    cdef uint64_t sm = seed
    cdef int i
    for i in range(4):
        state[i] = splitmix64_next(&sm)
    if state[0] == 0 and state[1] == 0 and state[2] == 0 and state[3] == 0:
        state[0] = 1


cdef inline uint64_t rng_next(uint64_t* s) noexcept nogil:
    """Next 64-bit output of xoshiro256**."""
    cdef uint64_t result = rotl64(s[1] * 5, 7) * 9
    cdef uint64_t t = s[1] << 17
    s[2] ^= s[0]
    s[3] ^= s[1]
    s[1] ^= s[2]
    s[0] ^= s[3]
    s[2] ^= t
    s[3] = rotl64(s[3], 45)
    return result


cdef inline double rng_uniform(uint64_t* s) noexcept nogil:
    """Uniform double in [0, 1) with 53 random bits."""
    return <double>(rng_next(s) >> 11) * (1.0 / 9007199254740992.0)


cdef inline double rng_range(uint64_t* s, double lo, double hi) noexcept nogil:
    """Uniform double in [lo, hi)."""
    return lo + (hi - lo) * rng_uniform(s)
