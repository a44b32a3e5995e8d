"""One exception hierarchy for everything the model layer rejects.

The service maps each class to an HTTP and a gRPC status in one table; the message is always meant for the
user who sent the bad input, so it names the element, field or value at fault.
"""


class MetaControllerError(Exception):
    """Base of every error this project raises on purpose."""

    def __init__(self, message: str) -> None:
        super().__init__(message)
        self.message = message


class InvalidInputError(MetaControllerError):
    """The caller sent something malformed (bad XML, wrong shapes, non-finite values, ...)."""


class InvalidMJCFError(InvalidInputError):
    """The MJCF text is not well-formed XML, is too large, or MuJoCo refuses to compile it."""


class UnsupportedEmbodimentError(InvalidInputError):
    """The model compiles but uses a feature the tokenizer cannot represent yet."""


class InvalidDataError(InvalidInputError):
    """A demonstration or dataset file does not match its embodiment or the on-disk format."""


class AdapterMismatchError(MetaControllerError):
    """An adapter was trained on another backbone (or is not an adapter at all)."""
