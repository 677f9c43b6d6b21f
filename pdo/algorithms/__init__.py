"""The paper's math and the baselines' rules, pure: kernels and determinants, DvD's joint term,
its lockstep hub's logic, the bandits, and the term's strength."""
