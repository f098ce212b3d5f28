"""FastAPI dashboard: swarm status over HTTP and an MCAP recording of everything on the bus."""
