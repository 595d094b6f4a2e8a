"""The digital Ouija board: a live top-down deck map served over HTTP, fed by the tracker.

- :mod:`patriot.board.store` — the append-only SQLite event log (its rows in
  :mod:`~patriot.board.log_records`, tables in :mod:`~patriot.board.log_schema`, row format in
  :mod:`~patriot.board.log_blocks`, retention in :mod:`~patriot.board.log_retention`);
- :mod:`patriot.board.state` — the deck picture rebuilt from it and the derived deck facts;
- :mod:`patriot.board.service` — log + state + push, usable in-process;
- :mod:`patriot.board.app` — the FastAPI app (SPEC 4a) and the page in ``static/``;
- :mod:`patriot.board.client` — :class:`BoardClient` for ``patriot track --board``;
- :mod:`patriot.board.replay` — feeding a poses file into a board at its own pace.
"""
