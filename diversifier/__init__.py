"""Diversity learner role: maximises the surrogate determinant over the top agents of the archive."""
