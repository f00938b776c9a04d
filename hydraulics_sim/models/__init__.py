"""Plant models as plain, numba-compiled functions ``rhs(t, y, u, p, dy)``."""
