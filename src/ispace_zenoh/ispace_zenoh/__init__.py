"""The links over Zenoh: the bridge (``ispace-bridge``), its keys and metadata, TLS."""
