"""Figures of simulated runs (`boundtrack plot`, `track --plot`): :mod:`boundtrack.plots.run`.

The package itself loads no plotting library: :mod:`boundtrack.plots.names` holds the figure and
format names the command line offers.
"""
