"""Identities: named bearer tokens, each with a role.

Tokens come from ``idopt token create`` (stored in the database: only their SHA-256, so a copy
of the database gives no token away) or from ``IDOPT_TOKENS``. A token is random and long
(:data:`~idopt.api.config.MIN_TOKEN_LENGTH` at least), so one unsalted hash suffices: there is
no dictionary to attack. With no token anywhere the service is in its loopback mode (every local
caller is the engineer ``local``).
"""

from __future__ import annotations

import hashlib
import re
import secrets
import threading
import time
from dataclasses import dataclass
from datetime import UTC, datetime

from sqlalchemy import select

from idopt.api.config import MIN_TOKEN_LENGTH, Role, ServiceSettings
from idopt.api.db import Database, TokenRow
from idopt.errors import Conflict, InvalidInput, NotFound

#: how long the answer to "are there tokens?" is reused (it is asked by every request)
CONFIGURED_TTL = 1.0
NAME_PATTERN = r"^[A-Za-z0-9_.@-]{1,100}$"


@dataclass(frozen=True)
class Principal:
    """Who is calling: the token's name (the audit's actor) and role; ``authenticated`` is False
    in the loopback mode, where nobody presents a token."""

    name: str
    role: Role
    authenticated: bool


LOCAL = Principal("local", Role.engineer, False)


def token_hash(token: str) -> str:
    return hashlib.sha256(token.encode()).hexdigest()


def new_token() -> str:
    return secrets.token_urlsafe(32)


class TokenService:
    def __init__(self, db: Database, settings: ServiceSettings) -> None:
        self.db = db
        self.env = {token_hash(t): spec for t, spec in settings.tokens.items()}
        self._lock = threading.Lock()
        self._configured: tuple[float, bool] = (-1.0, False)

    # --- managing (the CLI) ---------------------------------------------------------------------
    def create(self, name: str, role: Role) -> str:
        """A new token for ``name``; returned once, stored only as its hash."""
        if not re.fullmatch(NAME_PATTERN, name):
            raise InvalidInput(problems=[(("name",), "1 to 100 letters, digits or _.@-")])
        token = new_token()
        assert len(token) >= MIN_TOKEN_LENGTH
        with self.db.write_lock, self.db.sessions.begin() as s:
            if s.scalar(select(TokenRow).where(TokenRow.name == name)) is not None:
                raise Conflict(f"a token named {name!r} exists (revoked or not); choose another name")
            s.add(TokenRow(name=name, role=role.name, token_hash=token_hash(token)))
        self._configured = (-1.0, False)
        return token

    def revoke(self, name: str) -> TokenRow:
        with self.db.write_lock, self.db.sessions.begin() as s:
            row = s.scalar(select(TokenRow).where(TokenRow.name == name))
            if row is None:
                raise NotFound(f"no token named {name!r}")
            if row.revoked_at is None:
                row.revoked_at = datetime.now(UTC)
        self._configured = (-1.0, False)
        return row

    def list(self) -> list[TokenRow]:
        with self.db.sessions() as s:
            return list(s.scalars(select(TokenRow).order_by(TokenRow.name)))

    # --- checking (every request) ---------------------------------------------------------------
    def configured(self) -> bool:
        """Whether any token exists (so callers must authenticate); re-read at most every second."""
        if self.env:
            return True
        at, value = self._configured
        now = time.monotonic()
        if now - at < CONFIGURED_TTL:
            return value
        with self._lock:
            with self.db.sessions() as s:
                value = s.scalar(select(TokenRow.id).where(TokenRow.revoked_at.is_(None)).limit(1)) is not None
            self._configured = (now, value)
        return value

    def principal(self, token: str | None) -> Principal | None:
        """The caller of ``token``; :data:`LOCAL` when no tokens exist; None for a bad token."""
        if not self.configured():
            return LOCAL
        if not token:
            return None
        digest = token_hash(token)
        spec = self.env.get(digest)
        if spec is not None:
            return Principal(spec.name, spec.role, True)
        with self.db.sessions() as s:
            row = s.scalar(select(TokenRow).where(TokenRow.token_hash == digest, TokenRow.revoked_at.is_(None)))
        return Principal(row.name, Role[row.role], True) if row is not None else None


__all__ = ["LOCAL", "Principal", "TokenService", "new_token", "token_hash"]
