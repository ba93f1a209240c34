"""Frozen encoders: the offline MiniLM sentence encoder (``mowm.encoders.text``)."""
