"""The end-to-end demo: a held-out generated scene through export, run, fusion and evaluation."""
