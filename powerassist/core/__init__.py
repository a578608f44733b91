"""What every part of powerassist uses: results, input validation, sweeps, MCAP logs, plotting."""
