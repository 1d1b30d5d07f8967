"""planetscope: the service and the command line around the :mod:`model` package.

Five layers, each importing only those below it (the import-linter contracts in pyproject.toml hold it, and
``.ci/run`` checks them):

- :mod:`app.cli`: the ``planetscope`` command;
- :mod:`app.web`: the HTTP face: the application, its routes, schemas, middleware, OpenAPI document and
  console;
- :mod:`app.jobs` and :mod:`app.access`, independent of each other: the work behind the API (job dispatch,
  worker pool, task functions, fleet work) and who may do what (API keys, authentication);
- :mod:`app.persistence`: the database (tables, migrations, sessions, queries) and the blob store;
- :mod:`app.core`: what every layer shares: settings, logs, times, JSON, metrics, problem documents, the
  free-space floor.

Any layer may import :mod:`model`; :mod:`model` imports nothing of :mod:`app`.
"""
