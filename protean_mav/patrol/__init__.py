"""The endless patrol: the ring of mission slots (ring.py, pure: which slot may be written
when) and the key's item stream it carries (stream.py). The fleet (issue 19) reuses both."""
