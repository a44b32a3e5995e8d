"""Errors the SDK raises: one class, carrying the server's HTTP status / gRPC code and message."""


class ApiError(Exception):
    def __init__(self, status: int | str, type: str, message: str) -> None:
        super().__init__(f"{status} {type}: {message}")
        self.status = status
        """HTTP status (int) or gRPC status code name (str)."""
        self.type = type
        self.message = message
