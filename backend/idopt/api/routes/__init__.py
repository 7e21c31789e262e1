"""REST and websocket routes of the service."""
