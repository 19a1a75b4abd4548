"""Private: see flightjax/__init__.py for the public API."""
