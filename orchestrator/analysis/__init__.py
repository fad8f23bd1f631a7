"""Results and statistics: the results folder and its schema, EN 50317/50318 statistics, the acceptance envelope."""
