"""Counter-free per-loop random numbers for the kernels (splitmix64), so that a loop's
noise depends only on its own seed, never on its batch or thread."""
from numba import njit, uint64

_GOLDEN = uint64(0x9E3779B97F4A7C15)
_M1 = uint64(0xBF58476D1CE4E5B9)
_M2 = uint64(0x94D049BB133111EB)


@njit(cache=True, inline="always")
def splitmix(state):
    """One splitmix64 step: returns (new state, 64 random bits)."""
    state = state + _GOLDEN
    z = state
    z = (z ^ (z >> uint64(30))) * _M1
    z = (z ^ (z >> uint64(27))) * _M2
    return state, z ^ (z >> uint64(31))


@njit(cache=True, inline="always")
def unit(bits):
    """Uniform float in (0, 1) from 64 random bits."""
    return ((bits >> uint64(11)) + 0.5) * (1.0 / 9007199254740992.0)
