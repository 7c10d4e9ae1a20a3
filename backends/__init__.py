"""Inference backends: one module per backend behind one interface; the registry is in this file."""
