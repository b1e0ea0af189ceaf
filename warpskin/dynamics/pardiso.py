"""Intel MKL PARDISO (the direct solver ArtiSynth ships) for the step's symmetric systems, through ctypes.

Optional: needs the ``pypardiso`` package (``pip install warpskin[fast]``), whose MKL runtime it loads;
:func:`available` says whether it is there. One :class:`PardisoLDL` keeps one sparsity pattern: the
symbolic analysis (METIS nested-dissection ordering, symbolic factorisation) is done once, and
:meth:`PardisoLDL.factor` refactorises numerically for new values on the same pattern (the step's KKT
matrix changes every step, its pattern does not).

Settings: real symmetric indefinite (``mtype`` −2, Bunch–Kaufman pivoting within supernodes, with
symmetric weighted matching and scaling so that 1×1/2×2 pivots pair each pressure with a displacement
dof: no perturbed pivots on the quasi-definite KKT) or SPD (``mtype`` 2, Cholesky); zero-based CSR
upper triangle; ``threads`` MKL threads for this solver's calls (default 1: the step on one core).
"""

from __future__ import annotations

import ctypes

import numpy as np

from ..errors import SimulationError

_LIB = None
#: why MKL PARDISO could not be loaded (None while it loads or has not been tried)
LOAD_ERROR = None
_ERRORS = {-1: "input inconsistent", -2: "not enough memory", -3: "reordering problem",
           -4: "zero pivot, numerical factorisation or iterative refinement problem", -5: "unclassified (internal) error",
           -6: "reordering failed", -7: "diagonal matrix is singular", -8: "32-bit integer overflow",
           -9: "not enough memory for OOC", -10: "error opening OOC files", -11: "read/write error with OOC files"}


def _lib():
    """The MKL runtime's ``pardiso`` entry point (located the way pypardiso locates it), or None."""
    global _LIB
    if _LIB is None:
        try:
            from pypardiso.pardiso_wrapper import PyPardisoSolver

            lib = PyPardisoSolver().libmkl
            f = lib.pardiso
        except Exception as e:  # pypardiso or MKL absent (the reason kept in LOAD_ERROR)
            global LOAD_ERROR
            LOAD_ERROR = f"{type(e).__name__}: {e}"
            _LIB = False
            return None
        P = ctypes.POINTER
        i32 = P(ctypes.c_int32)
        f.argtypes = [P(ctypes.c_int64), i32, i32, i32, i32, i32, ctypes.c_void_p, i32, i32, i32, i32, i32, i32,
                      ctypes.c_void_p, ctypes.c_void_p, i32]
        f.restype = None
        _LIB = (lib, f)
    return _LIB or None


def available() -> bool:
    """True when MKL PARDISO can be loaded (the ``pypardiso`` package and its MKL runtime)."""
    return _lib() is not None


class PardisoLDL:
    """Factorisation of a symmetric sparse matrix given by its upper triangle (CSR, sorted indices).

    ``PardisoLDL(U, mtype=-2)`` analyses the pattern of ``U`` (n × n, scipy CSR upper triangle incl. the
    diagonal) and factorises its values; ``factor(data)`` refactorises new values on the same pattern
    (``data`` aligned with ``U.indices``); ``solve(b)`` for b (n,) or (n, k). ``perturbed`` is the number
    of perturbed pivots of the last factorisation (0: an exact LDLᵀ), ``inertia`` (positive, negative).
    ``order`` (n,) a fill-reducing order to use instead of PARDISO's (``order[k]`` = the row eliminated k-th;
    no matching then); ``order="return"`` only analyses, with PARDISO's METIS order in ``self.order``."""

    def __init__(self, U, *, mtype: int = -2, threads: int = 1, order=None):
        lib = _lib()
        if lib is None:
            raise SimulationError("MKL PARDISO is not available: pip install pypardiso (warpskin[fast])")
        self._mkl, self._f = lib
        self.n = int(U.shape[0])
        self.mtype = int(mtype)
        self.threads = int(threads)
        self.indptr = np.ascontiguousarray(U.indptr, dtype=np.int32)
        self.indices = np.ascontiguousarray(U.indices, dtype=np.int32)
        self.pt = np.zeros(64, dtype=np.int64)
        ip = self.iparm = np.zeros(64, dtype=np.int32)
        ip[0] = 1  # no solver defaults
        ip[1] = 2  # METIS nested dissection
        ip[7] = 0  # no PARDISO iterative refinement (the caller checks the residual)
        ip[9] = 13 if mtype == -2 else 8  # pivot perturbation 1e-13 (none happen with matching)
        matching = mtype == -2 and order is None
        ip[10] = 1 if matching else 0  # scaling
        ip[12] = 1 if matching else 0  # symmetric weighted matching (2×2 pivots pressure–displacement)
        self.matching = matching
        if isinstance(order, str):  # "return": PARDISO's own order, no matching
            ip[4] = 2
            self.perm = np.zeros(self.n, dtype=np.int32)
        elif order is not None:
            ip[4] = 1
            self.perm = np.ascontiguousarray(order, dtype=np.int32)
        else:
            self.perm = None
        ip[17] = -1  # report nnz(L)
        ip[34] = 1  # zero-based indices
        self._data = None
        self.analyse(U.data)
        if isinstance(order, str):
            self.order = self.perm.copy()
            return
        self.factor(U.data)

    def analyse(self, data):
        """Symbolic analysis (ordering, symbolic factorisation; with matching, the matching and scaling of
        these values ``data``), kept for later :meth:`factor` calls."""
        self._call(11, np.zeros(self.n), np.ascontiguousarray(data, dtype=np.float64))
        self.nnz_factor = int(self.iparm[17])

    def _call(self, phase, b, data):
        P = ctypes.POINTER
        i32 = lambda v: ctypes.byref(ctypes.c_int32(v))  # noqa: E731
        b = np.asfortranarray(b, dtype=np.float64)
        x = np.zeros_like(b)
        err = ctypes.c_int32(0)
        prev = self._mkl.MKL_Set_Num_Threads_Local(self.threads)
        try:
            self._f(self.pt.ctypes.data_as(P(ctypes.c_int64)), i32(1), i32(1), i32(self.mtype), i32(phase), i32(self.n),
                    data.ctypes.data, self.indptr.ctypes.data_as(P(ctypes.c_int32)),
                    self.indices.ctypes.data_as(P(ctypes.c_int32)),
                    None if self.perm is None else self.perm.ctypes.data_as(P(ctypes.c_int32)),
                    i32(1 if b.ndim == 1 else b.shape[1]),
                    self.iparm.ctypes.data_as(P(ctypes.c_int32)), i32(0), b.ctypes.data, x.ctypes.data, ctypes.byref(err))
        finally:
            self._mkl.MKL_Set_Num_Threads_Local(prev)
        if err.value != 0:
            raise SimulationError(f"PARDISO phase {phase} failed ({err.value}: {_ERRORS.get(err.value, 'unknown')}) "
                                  f"on a {self.n}×{self.n} system")
        return x

    def factor(self, data):
        """Numeric refactorisation for new values ``data`` (nnz,) on the analysed pattern."""
        data = np.ascontiguousarray(data, dtype=np.float64)
        if len(data) != len(self.indices):
            raise SimulationError(f"PARDISO: {len(data)} values for a pattern of {len(self.indices)} entries")
        self._data = data
        self._call(22, np.zeros(self.n), data)
        self.perturbed = int(self.iparm[13])
        self.inertia = (int(self.iparm[21]), int(self.iparm[22]))
        return self

    def solve(self, b):
        """x = A⁻¹ b for b (n,) or (n, k) with the last factorisation."""
        b = np.asarray(b, dtype=np.float64)
        x = self._call(33, b, self._data)
        return np.ascontiguousarray(x)

    def __reduce__(self):  # the MKL handle (pt) is process memory: a copy would free it twice
        raise TypeError("a PARDISO factorisation cannot be copied or pickled; build the solver again in the copy")

    def __del__(self):
        try:
            if self.pt.any():
                self._call(-1, np.zeros(self.n), np.zeros(1))
        except Exception:
            pass


class SymmetricFactorCache:
    """Factorisations of symmetric matrices whose pattern repeats (one step's KKT system after another):
    ``cache.factor(K)`` for K (n × n, scipy sparse, symmetric) returns a :class:`PardisoLDL` factorised for
    K, analysing the pattern only when it differs from the last one (``analyses`` counts them).

    ``constraints_from`` (KKT matrices, mtype −2): the index of the first constraint row. Then the pattern is
    first tried with PARDISO's METIS order modified so that each constraint row is eliminated after
    ``after`` of the unknowns it couples to (a minimum-degree order eliminates each pressure *before* its
    element's dofs, a pivot of only −ε, which PARDISO perturbs), without matching: 148 vs 212 MFlop on the
    tongue. A factorisation with perturbed pivots switches the cache to PARDISO's order with matching and
    scaling for good (``mode``)."""

    def __init__(self, *, mtype: int = -2, threads: int = 1, constraints_from: int | None = None, after: int = 6):
        self.mtype, self.threads = int(mtype), int(threads)
        self.analyses = 0
        self._pat = None
        self.constraints_from, self.after = constraints_from, int(after)
        self.mode = "constraints-after" if (constraints_from is not None and mtype == -2) else "pardiso"

    def _constrained_order(self, K, U):
        """PARDISO's METIS order of U with each constraint row moved right after the ``after``-th (in that
        order) of the unknowns its column of K couples to."""
        base = PardisoLDL(U, mtype=self.mtype, threads=self.threads, order="return").order.astype(np.int64)
        pos = np.empty_like(base)
        pos[base] = np.arange(len(base))
        n0 = self.constraints_from
        later = {}
        for p in range(n0, K.shape[0]):
            nb = K.indices[K.indptr[p]: K.indptr[p + 1]]
            nb = nb[nb < n0]
            if not len(nb):
                continue
            srt = nb[np.argsort(pos[nb])]
            later.setdefault(int(srt[min(len(srt), self.after) - 1]), []).append(p)
        moved = {p for ps in later.values() for p in ps}
        out = []
        for i in base:
            if int(i) in moved:
                continue
            out.append(int(i))
            out.extend(later.get(int(i), ()))
        return np.array(out, dtype=np.int32)

    def _new_ldl(self, K, U):
        if self.mode == "constraints-after":
            ldl = PardisoLDL(U, mtype=self.mtype, threads=self.threads, order=self._constrained_order(K, U))
            if ldl.perturbed == 0:
                return ldl
            self.mode = "pardiso"
        return PardisoLDL(U, mtype=self.mtype, threads=self.threads)

    def factor(self, K):
        """(PardisoLDL factorised for K, K as CSC with sorted indices)."""
        import scipy.sparse as sp

        K = K.tocsc()
        if not K.has_sorted_indices:
            K.sort_indices()
        pc = self._pat
        same = pc is not None and pc["indptr"].shape == K.indptr.shape and pc["indices"].shape == K.indices.shape \
            and np.array_equal(pc["indptr"], K.indptr) and np.array_equal(pc["indices"], K.indices)
        if not same:
            # K is symmetric: its CSC arrays are those of its CSR, and its CSC lower triangle is the CSR upper one
            col = np.repeat(np.arange(K.shape[0]), np.diff(K.indptr))
            mask = K.indices >= col
            counts = np.bincount(col[mask], minlength=K.shape[0])
            U = sp.csr_matrix((K.data[mask], K.indices[mask], np.concatenate([[0], np.cumsum(counts)])), shape=K.shape)
            self._pat = pc = dict(indptr=K.indptr.copy(), indices=K.indices.copy(), mask=mask, ldl=self._new_ldl(K, U))
            self.analyses += 1
        else:
            data = K.data[pc["mask"]]
            pc["ldl"].factor(data)
            if pc["ldl"].perturbed and self.mtype == -2:
                if not pc["ldl"].matching:  # the constrained order met a small pivot: PARDISO's matching from now on
                    self.mode = "pardiso"
                    U = sp.csr_matrix((data, pc["ldl"].indices, pc["ldl"].indptr), shape=K.shape)
                    pc["ldl"] = PardisoLDL(U, mtype=self.mtype, threads=self.threads)
                else:
                    # the matching and scaling (computed in the analysis, from the values then) no longer fit:
                    # redo the analysis for these values
                    pc["ldl"].analyse(data)
                    pc["ldl"].factor(data)
                self.analyses += 1
        return pc["ldl"], K
