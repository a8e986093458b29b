"""The HTTP layer: routers, dependencies, schemas and the error handler."""
