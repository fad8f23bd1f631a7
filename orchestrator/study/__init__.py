"""Studies of many runs: the executor, the study job, sweep, paper, paper --sweep, validate, hil."""
