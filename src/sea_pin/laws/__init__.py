"""Closed-loop laws: the interface (:mod:`.base`), the paper's method (:mod:`.paper`), and more."""
