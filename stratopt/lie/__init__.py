"""Free Lie algebra layer: Hall basis, tensor algebra, Hall coordinates, formal ODE, words.

Conventions are those of ``MATH.md`` sections 1-4: the bracket is the commutator
``[P, Q] = PQ - QP``;
``e^A e^B`` means "A first"; backward coordinates ``S = e^{h_s B_s} ... e^{h_1 B_1}``, forward
``S = e^{h_1 B_1} ... e^{h_s B_s}``; the Hall basis is ordered as iisignature's ``'H'`` basis.
Indices are 0-based in code, letters in names are 1-based. This layer knows nothing about robots.
"""

from .coordinates import (
    backward_coordinates_of_word,
    backward_from_first_kind,
    backward_from_group,
    first_kind_from_backward,
    first_kind_from_group,
    forward_coordinates_of_word,
    forward_from_group,
    group_from_backward,
    group_from_first_kind,
    group_from_forward,
    group_from_word,
)
from .formal_ode import FormalODE, FormalODESolution
from .hall import HallBasis, HallElement, witt_dimension
from .synthesis import (
    KernelReducer,
    merge_word,
    realise_element,
    reducer_from_kernel,
    synthesize_word,
    word_inverse,
)
from .tensor import TensorAlgebra, TruncatedTensor, hall_expansion_exact

__all__ = [
    "FormalODE",
    "FormalODESolution",
    "HallBasis",
    "HallElement",
    "KernelReducer",
    "TensorAlgebra",
    "TruncatedTensor",
    "backward_coordinates_of_word",
    "backward_from_first_kind",
    "backward_from_group",
    "first_kind_from_backward",
    "first_kind_from_group",
    "forward_coordinates_of_word",
    "forward_from_group",
    "group_from_backward",
    "group_from_first_kind",
    "group_from_forward",
    "group_from_word",
    "hall_expansion_exact",
    "merge_word",
    "realise_element",
    "reducer_from_kernel",
    "synthesize_word",
    "witt_dimension",
    "word_inverse",
]
