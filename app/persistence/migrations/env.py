"""Alembic environment: migrations run against the URL the service was given (app.persistence.db.alembic_config)."""

from __future__ import annotations

from alembic import context
from sqlalchemy import pool

from app.persistence.db import Base, make_engine

config = context.config
target_metadata = Base.metadata


def run_migrations_offline() -> None:
    context.configure(
        url=config.get_main_option("sqlalchemy.url"),
        target_metadata=target_metadata,
        literal_binds=True,
        render_as_batch=True,
    )
    with context.begin_transaction():
        context.run_migrations()


def run_migrations_online() -> None:
    shared = config.attributes.get("connection")
    if shared is not None:
        # app.persistence.db.migrate's connection, which holds the migration lock in its transaction
        context.configure(connection=shared, target_metadata=target_metadata, render_as_batch=True)
        with context.begin_transaction():
            context.run_migrations()
        return
    url = config.get_main_option("sqlalchemy.url")
    if not url:
        raise RuntimeError("the migrations run with sqlalchemy.url set (app.persistence.db.alembic_config)")
    engine = make_engine(url)
    try:
        with engine.connect() as connection:
            # SQLite cannot ALTER most things: batch mode rebuilds tables instead
            context.configure(
                connection=connection, target_metadata=target_metadata, render_as_batch=True, poolclass=pool.NullPool
            )
            with context.begin_transaction():
                context.run_migrations()
    finally:
        engine.dispose()


if context.is_offline_mode():
    run_migrations_offline()
else:
    run_migrations_online()
