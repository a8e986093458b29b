"""Request and response schemas of the HTTP API, in families per resource."""
