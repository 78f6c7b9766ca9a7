"""Grasp Explorer: the numerical engine (``server.engine``) and, later, its REST API."""
