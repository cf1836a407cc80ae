"""Named exceptions of rollrl.

Every model validates its inputs and raises one of these, naming the argument and the value,
instead of letting a NaN flow on into a state.
"""


class RollrlError(Exception):
    """Base class of rollrl's own exceptions."""


class InvalidInputError(RollrlError, ValueError):
    """An argument has a wrong shape, a non-finite value or an impossible value."""


class NonConvexSurfaceError(RollrlError, ValueError):
    """A model that needs a strictly convex surface was given one that is not."""


class SingularConfigurationError(RollrlError, ArithmeticError):
    """The kinematics are singular here (e.g. d_z → 0 between the plates, K_r not invertible)."""


class ConvergenceError(RollrlError, ArithmeticError):
    """An iterative solve (e.g. a support point) did not converge to its tolerance."""
