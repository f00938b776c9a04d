"""The numba options every plant's compiled code uses.

Allocating code (a solver's run loop and the like) compiles with ``ALLOCATING``; the
models and the solvers' kernels allocate nothing and compile with ``JIT``: without numba's
reference counting (NRT, the private ``_nrt`` flag; an allocation there fails to compile).
With it, each call of a right-hand side incremented and decremented the counts of its 4
arrays atomically, plus those of the helpers it calls (the EP bench's rhs: about a fifth
slower). Every function is cached on disk, under a key of the compiled sources
(:func:`hydraulics_sim.numba_source_digest`).
"""
ALLOCATING = {"cache": True, "nogil": True, "fastmath": False, "error_model": "numpy"}
JIT = dict(ALLOCATING, _nrt=False)
