"""Topic-level network impairment relay with netem semantics.

Delay, jitter, loss, duplication, reordering, rate, queue limit and deadline.
"""
