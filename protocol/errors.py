"""The protocol package's exceptions.

One small tree, in the manner of h11: ``EncodeError`` is our own misuse (a value that cannot be
put on the wire), ``DecodeError`` is bad bytes from a peer, ``CodebookError`` a codebook file that
breaks the rules, ``SolverError`` a decoder QP the solver could not solve. Every message names the
offending value, the limit and, where there is one, the fix.
"""

from __future__ import annotations


class ProtocolError(Exception):
    """Base of every error raised by :mod:`protocol`."""


class EncodeError(ProtocolError):
    """A message cannot be encoded: a field is out of range or of the wrong size."""


class DecodeError(ProtocolError):
    """Bytes received from a peer are not a valid message."""


class CodebookError(ProtocolError):
    """A codebook (the set of abstraction templates) is invalid."""


class SolverError(ProtocolError):
    """The decoder's quadratic program could not be solved."""
