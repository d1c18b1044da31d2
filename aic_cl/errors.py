"""The one exception family for user mistakes.

Anything a user can get wrong (a scene file, a mesh, a setting) raises a subclass of
:class:`AicError` with a message that names the file, element or setting, *before* any
rendering work starts.  The CLI prints the message alone and exits with status 2.
"""

__all__ = ["AicError", "SceneError", "SettingsError"]


class AicError(Exception):
    """A mistake in the input: the message says what is wrong and where."""


class SceneError(AicError, ValueError):
    """The scene file, a file it names, or its content cannot be used."""


class SettingsError(AicError, ValueError):
    """A render setting is impossible (out of range, unknown name, too large for this machine)."""
