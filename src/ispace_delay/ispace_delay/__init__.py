"""Topic-level network impairment relay (netem semantics): delay, jitter, loss, duplication,
reordering, rate, deadline.
"""
