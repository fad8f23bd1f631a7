"""Reports and plots (matplotlib): a run's plots, the paper's figures, a sweep's plots, the line and route reports."""
