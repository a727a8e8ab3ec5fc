"""Representations of a reflection group, checked on construction.

A representation gives each generator an orthogonal d x d matrix. The group
axioms (orthogonal, squares to I, generators commute) are verified when it is
built, so a wrong mirror map fails loudly here instead of training silently
on nonsense. Batched mirroring goes through :mod:`skoop._native`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from numpy.typing import ArrayLike

from skoop import _native
from skoop.symmetry.group import ReflectionGroup, SymmetryError

AXIOM_ATOL = 1e-9


@dataclass(frozen=True)
class IsotypicDecomposition:
    """An orthonormal change of basis that groups coordinates by irrep.

    ``basis`` is Q (d x d, orthogonal): x_iso = Q.T @ x. Its columns come in
    blocks, one per irrep of the group in index order (trivial first), and
    Q.T rho(g) Q = diag(chi_s(g) I_{dims[s]}). Blocks may be empty.
    """

    basis: np.ndarray
    dims: tuple[int, ...]

    @property
    def slices(self) -> tuple[slice, ...]:
        ends = np.cumsum((0,) + self.dims)
        return tuple(slice(int(a), int(b)) for a, b in zip(ends[:-1], ends[1:], strict=True))

    def block(self, irrep: int) -> np.ndarray:
        """Q's columns spanning the isotypic subspace of `irrep` (d x dims[irrep])."""
        return self.basis[:, self.slices[irrep]]


class Rep:
    """A representation of `group` on R^dim."""

    def __init__(self, group: ReflectionGroup, generator_matrices: Mapping[str, np.ndarray], name: str = ""):
        self.group = group
        self.name = name
        missing = [g for g in group.generators if g not in generator_matrices]
        extra = [g for g in generator_matrices if g not in group.generators]
        if missing or extra:
            raise SymmetryError(
                f"representation {name!r} of {group.name} needs matrices for exactly {group.generators}"
                f" (missing {missing}, unknown {extra})"
            )
        mats = {}
        for g in group.generators:
            m = np.array(generator_matrices[g], dtype=np.float64)
            if m.ndim != 2 or m.shape[0] != m.shape[1] or m.shape[0] == 0:
                raise SymmetryError(f"{name!r}: the matrix of {g!r} must be square and non-empty, got {m.shape}")
            if not np.all(np.isfinite(m)):
                raise SymmetryError(f"{name!r}: the matrix of {g!r} has NaN or infinite entries")
            mats[g] = m
        dims = {m.shape[0] for m in mats.values()}
        if len(dims) != 1:
            raise SymmetryError(f"{name!r}: generator matrices differ in size {sorted(dims)}")
        self.dim = dims.pop()
        self._generators = mats
        #: set by :meth:`regular`: the element-major regular layout, which
        #: equivariant layers exploit; None for every other representation
        self.regular_copies: int | None = None
        self._check_axioms()

    # --- constructors

    @classmethod
    def signed_perm(
        cls, group: ReflectionGroup, actions: Mapping[str, tuple[ArrayLike, ArrayLike]], name: str = ""
    ) -> Rep:
        """From (perm, signs) per generator, meaning (rho x)_i = signs[i] * x[perm[i]]."""
        mats = {}
        for g, (perm_like, signs_like) in actions.items():
            perm, signs = np.asarray(perm_like), np.asarray(signs_like, dtype=np.float64)
            d = len(perm)
            if sorted(perm.tolist()) != list(range(d)) or signs.shape != (d,):
                raise SymmetryError(f"{name!r}: the action of {g!r} is not a signed permutation of {d} coordinates")
            m = np.zeros((d, d))
            m[np.arange(d), perm] = signs
            mats[g] = m
        return cls(group, mats, name)

    @classmethod
    def trivial(cls, group: ReflectionGroup, dim: int = 1, name: str = "trivial") -> Rep:
        return cls(group, {g: np.eye(dim) for g in group.generators}, name)

    @classmethod
    def regular(cls, group: ReflectionGroup, copies: int = 1, name: str = "regular") -> Rep:
        """`copies` copies of the regular representation, laid out element-major:
        coordinate (h, c) sits at h * copies + c and rho(g) moves it to (g h, c).
        Pointwise nonlinearities commute with it (it permutes coordinates)."""
        if copies < 1:
            raise SymmetryError(f"a regular representation needs at least one copy, got {copies}")
        actions = {}
        for i, g in enumerate(group.generators):
            perm = np.empty(group.order * copies, dtype=np.int64)
            for h in group.elements:
                # (rho x)[(g h, c)] = x[(h, c)], i.e. out index g^h reads from h
                perm[(h ^ (1 << i)) * copies + np.arange(copies)] = h * copies + np.arange(copies)
            actions[g] = (perm, np.ones(len(perm)))
        rep = cls.signed_perm(group, actions, name)
        rep.regular_copies = copies
        return rep

    @classmethod
    def direct_sum(cls, reps: Sequence[Rep], name: str = "") -> Rep:
        if not reps:
            raise SymmetryError("a direct sum needs at least one representation")
        group = reps[0].group
        if any(r.group != group for r in reps):
            raise SymmetryError("cannot sum representations of different groups")
        mats = {}
        for g in group.generators:
            d = sum(r.dim for r in reps)
            m, off = np.zeros((d, d)), 0
            for r in reps:
                m[off : off + r.dim, off : off + r.dim] = r._generators[g]
                off += r.dim
            mats[g] = m
        return cls(group, mats, name or "+".join(r.name for r in reps))

    def __add__(self, other: Rep) -> Rep:
        return Rep.direct_sum([self, other])

    def repeat(self, copies: int, name: str = "") -> Rep:
        return Rep.direct_sum([self] * copies, name or f"{copies}x{self.name}")

    # --- evaluation

    def matrix(self, element: int) -> np.ndarray:
        """rho(element) as a dense float64 matrix."""
        m = np.eye(self.dim)
        for g in self.group.generator_names(element):
            m = self._generators[g] @ m
        return m

    def native(self, element: int) -> _native.Representation:
        """rho(element) as a native operator for batched mirroring."""
        return self._natives[element]

    @cached_property
    def _natives(self) -> dict[int, _native.Representation]:
        return {e: _native.Representation(self.matrix(e)) for e in self.group.elements}

    def act(self, element: int, x: np.ndarray) -> np.ndarray:
        """rho(element) applied to every vector of x (..., dim)."""
        return self.native(element).apply(x)

    @property
    def is_signed_permutation(self) -> bool:
        return all(self.native(e).is_signed_permutation for e in self.group.elements)

    def character(self, element: int) -> float:
        return float(np.trace(self.matrix(element)))

    @cached_property
    def multiplicities(self) -> tuple[int, ...]:
        """How often each irrep occurs, from characters alone."""
        g = self.group
        return tuple(
            int(round(sum(g.character(s, e) * self.character(e) for e in g.elements) / g.order)) for s in g.irreps
        )

    @cached_property
    def isotypic(self) -> IsotypicDecomposition:
        """Orthonormal isotypic basis, from the projectors
        P_s = (1/|G|) sum_g chi_s(g) rho(g) by Gram-Schmidt on their columns
        (for signed permutations this gives sparse +-1/sqrt(2) vectors)."""
        g = self.group
        columns, dims = [], []
        for s in g.irreps:
            proj = (
                sum((g.character(s, e) * self.matrix(e) for e in g.elements), np.zeros((self.dim, self.dim))) / g.order
            )
            block: list[np.ndarray] = []
            for j in range(self.dim):
                if len(block) == self.multiplicities[s]:
                    break
                v = proj[:, j].copy()
                for b in block:
                    v -= b * (b @ v)
                norm = np.linalg.norm(v)
                if norm > 1e-8:
                    block.append(v / norm)
            if len(block) != self.multiplicities[s]:
                raise SymmetryError(f"{self.name!r}: isotypic decomposition failed for {g.irrep_name(s)}")
            columns.extend(block)
            dims.append(len(block))
        q = np.stack(columns, axis=1)
        q[np.abs(q) < 1e-14] = 0.0
        return IsotypicDecomposition(basis=q, dims=tuple(dims))

    @classmethod
    def isotypic_layout(cls, group: ReflectionGroup, dims: Sequence[int], name: str = "isotypic") -> Rep:
        """dims[s] coordinates of each irrep s in turn (trivial first): every
        generator acts as a diagonal of +-1."""
        if len(dims) != group.order or any(d < 0 for d in dims) or sum(dims) == 0:
            raise SymmetryError(
                f"{name!r}: need {group.order} non-negative irrep dimensions, not all 0; got {list(dims)}"
            )
        mats = {}
        for i, gen in enumerate(group.generators):
            diag = np.concatenate(
                [np.full(d, float(group.character(s, 1 << i))) for s, d in zip(group.irreps, dims, strict=True)]
            )
            mats[gen] = np.diag(diag)
        return cls(group, mats, name)

    def in_isotypic_basis(self, name: str = "") -> Rep:
        """The same representation in its isotypic basis: every generator
        acts as a diagonal of +-1, trivial coordinates first."""
        return Rep.isotypic_layout(self.group, self.isotypic.dims, name or f"{self.name} (isotypic)")

    # --- checks

    def _check_axioms(self) -> None:
        eye = np.eye(self.dim)
        for g, m in self._generators.items():
            if not np.allclose(m @ m.T, eye, atol=AXIOM_ATOL):
                raise SymmetryError(f"{self.name!r}: the matrix of {g!r} is not orthogonal")
            if not np.allclose(m @ m, eye, atol=AXIOM_ATOL):
                bad = int(np.argmax(np.abs(m @ m - eye).max(axis=1)))
                raise SymmetryError(
                    f"{self.name!r}: applying {g!r} twice is not the identity (coordinate {bad} does not come back)"
                )
        gens = list(self._generators.items())
        for i, (a, ma) in enumerate(gens):
            for b, mb in gens[i + 1 :]:
                if not np.allclose(ma @ mb, mb @ ma, atol=AXIOM_ATOL):
                    raise SymmetryError(f"{self.name!r}: the actions of {a!r} and {b!r} do not commute")

    def __repr__(self) -> str:
        return f"Rep({self.name!r}, {self.group.name}, dim={self.dim}, multiplicities={self.multiplicities})"


def latent_rep(state: Rep, multiplier: int, name: str = "koopman latent") -> Rep:
    """The Koopman latent's representation: `multiplier` copies of the state's
    isotypic content, laid out in the isotypic basis (all trivial coordinates,
    then each sign irrep's), as the ecDAE uses it."""
    if multiplier < 1:
        raise SymmetryError(f"latent multiplier must be at least 1, got {multiplier}")
    return Rep.isotypic_layout(state.group, [multiplier * d for d in state.isotypic.dims], name)
