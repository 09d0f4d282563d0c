"""The application on top of the library: the command line, building and running scenarios,
compare, sweep, bench, plots and video."""
