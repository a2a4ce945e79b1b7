"""The operator's console: a web page over one WebSocket to a node on the loop's graph."""
