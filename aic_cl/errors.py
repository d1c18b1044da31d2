"""The exceptions: one family for user mistakes, one for the project's own failures.

Anything a user can get wrong (a scene file, a mesh, a setting) raises a subclass of
:class:`AicError` with a message that names the file, element or setting, *before* any
rendering work starts.  The CLI prints the message alone and exits with status 2.

:class:`KernelBuildError` is not the user's: a kernel of ``cl/`` that the OpenCL compiler
rejects is a bug of aic_cl (or of the OpenCL platform).  The CLI prints the file, the
flags and the compiler's log and exits with status 70 (EX_SOFTWARE).
"""

__all__ = ["AicError", "SceneError", "SettingsError", "KernelBuildError"]


class AicError(Exception):
    """A mistake in the input: the message says what is wrong and where."""


class SceneError(AicError, ValueError):
    """The scene file, a file it names, or its content cannot be used."""


class SettingsError(AicError, ValueError):
    """A render setting is impossible (out of range, unknown name, too large for this machine)."""


class KernelBuildError(RuntimeError):
    """The OpenCL compiler rejected ``path`` built with ``flags``; ``log`` is what it said."""

    def __init__(self, path: str, flags: tuple = (), log: str = ""):
        self.path, self.flags, self.log = path, tuple(flags), log
        super().__init__(f"kernel {path} failed to build ({' '.join(self.flags) or 'no flags'}); "
                         f"this is a bug of aic_cl, not of the input: please report it with the compiler's "
                         f"log:\n{log}")

    def __reduce__(self):  # Dask workers send it back pickled
        return (type(self), (self.path, self.flags, self.log))
