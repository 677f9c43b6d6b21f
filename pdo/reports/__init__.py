"""`pdo report`: an experiment folder's tables beside the paper's (paper_results.py), rliable
statistics, archive pictures, dynamics and curves, written as report.md with its figures."""
