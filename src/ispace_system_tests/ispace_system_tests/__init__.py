"""The system's own tests: the whole loop, the commands, the packages and the docs."""
