"""The one exception family of hybridocc.

Every problem with user input -- a missing file, an empty mesh, a probe with NaN texels, a
parameter out of range, a size that would not fit in memory -- raises a subclass of
:class:`HybridoccError`, which is itself a :class:`ValueError`.  Kernels never see bad input:
the public function in front of each kernel validates first.
"""


class HybridoccError(ValueError):
    """Base class of every error hybridocc raises for bad input."""


class InputFileError(HybridoccError):
    """A file is missing, unreadable, or not in a format hybridocc understands."""


class SceneError(HybridoccError):
    """A mesh or scene is empty, degenerate, or holds non-finite values."""


class ProbeError(HybridoccError):
    """A light probe is malformed: wrong shape, NaN, Inf or negative texels."""


class ParameterError(HybridoccError):
    """A parameter value is out of its documented range."""


class ResourceError(HybridoccError):
    """The requested sizes would need more memory than the machine has."""


class TruthDependencyError(HybridoccError):
    """The optional ray-casting dependency (embreex) is not installed."""


class DistDependencyError(HybridoccError):
    """Dask (the ``dist`` extra) is not installed."""


class StoreAccessError(InputFileError):
    """An object store could not be reached or answered with an error other than a refusal (no
    network, throttling, a 5xx): perhaps passing, so a sweep tries the entry again (``retryable``)."""

    retryable = True


class StoreDependencyError(HybridoccError):
    """A store URL whose fsspec backend is not installed (the ``s3`` or ``gcs`` extra)."""


class HybridoccWarning(UserWarning):
    """Input that renders, but to an image that is empty for a reason the user should know: no
    pixel covered, or a light list that is black.  The command line prints it as one line,
    ``hybridocc: warning: ...``."""


class NonFiniteError(ParameterError):
    """The candidate holds NaN or Inf values; ``counts`` and ``positions`` say how many and where."""

    def __init__(self, message, *, counts, positions):
        super().__init__(message)
        self.counts = counts
        self.positions = positions


class UninformativeReferenceWarning(HybridoccWarning):
    """A comparison's reference layer is constant or nearly so (``Comparison.uninformative``
    says why): passing it cannot tell a right implementation from a wrong one."""
