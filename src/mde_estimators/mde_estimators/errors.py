"""The MDEs' errors: a request the estimators cannot answer, artifacts they cannot load."""


class MdeError(ValueError):
    """A request the estimators cannot answer (unknown model or skill, malformed batch)."""


class ArtifactError(RuntimeError):
    """Artifacts that cannot be loaded; the message names the file and what is wrong."""
