"""API routers: participant v1, researcher v1, clips, the front end."""
