"""The dashboard: bench topics -> one JSON snapshot (state) -> the page (server, web/); a bag replayed into it
(replay); the headless-Chromium driver its tests and the bench benchmark use (browser)."""
