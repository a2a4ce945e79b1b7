"""pymunk simulator of the iSpace floor: differential-drive UGVs among static obstacles."""
