"""A Foxglove WebSocket server on the loop's topics (``ispace foxglove``)."""
