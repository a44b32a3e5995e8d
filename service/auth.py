"""API keys -> owners. Both transports pass the raw `Authorization` value; nothing else reads keys."""

import hashlib
import hmac

from metacontroller.service.errors import UnauthenticatedError

PUBLIC_OWNER = "public"
"""Owner of everything when no API key is configured."""


def owner_of(key: str) -> str:
    """A key's owner id: a hash, so the database never holds a usable key."""
    return "key-" + hashlib.sha256(key.encode()).hexdigest()[:24]


class Authenticator:
    def __init__(self, api_keys: tuple[str, ...]) -> None:
        self._keys = tuple(k.encode() for k in api_keys)

    @property
    def enabled(self) -> bool:
        return bool(self._keys)

    def owner(self, authorization: str | None) -> str:
        """The owner behind `Bearer <key>`; UnauthenticatedError when keys are configured and it is wrong."""
        if not self._keys:
            return PUBLIC_OWNER
        scheme, _, key = (authorization or "").partition(" ")
        if scheme.lower() != "bearer" or not key.strip():
            raise UnauthenticatedError("missing API key: send 'Authorization: Bearer <key>'")
        candidate = key.strip().encode()
        # Compare against every key in constant time: timing must not reveal a key's prefix.
        matches = [hmac.compare_digest(candidate, k) for k in self._keys]
        if not any(matches):
            raise UnauthenticatedError("unknown API key")
        return owner_of(candidate.decode())
