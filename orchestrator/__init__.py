"""FMI master, scenarios, results, statistics and the `pcsim` command line."""
