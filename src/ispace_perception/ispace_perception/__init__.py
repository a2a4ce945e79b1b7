"""LoG edge map and UGV pose from the overhead image (Gupta, Masoud, Chow 2010, Sec. III.A)."""
